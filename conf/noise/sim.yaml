# Simulation (paper Figs. 3-4): sigma_R = 1 cm per axis and a small nugget.
name: sim
measurement_var_m2: 1.0e-4
state_noise_var: 1.0e-8
sensor_var_m2: null        # the simulated sensor has the noise the filter assumes
