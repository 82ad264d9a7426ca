# The paper's real-robot setting (Figs. 5-6): conservative sigma_R^2 and stabilising noise.
name: real
measurement_var_m2: 0.01
state_noise_var: 0.005
