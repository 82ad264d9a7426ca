# The paper's real-robot setting (Figs. 5-6): a conservative filter sigma_R^2 and stabilising noise.
name: real
measurement_var_m2: 0.01   # what the filter assumes (the paper's tuning)
state_noise_var: 0.005     # sigma_Q^2, the paper's stabilising noise
sensor_var_m2: 9.0e-4      # simulated sensor: +-5 cm in 90 % of cases per axis -> sigma ~ 3 cm
