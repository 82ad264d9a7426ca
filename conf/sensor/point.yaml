# The marker's 3-D position in the measurement frame, isotropic noise noise.measurement_var_m2 (the paper's).
_target_: bodyschema.config.PointSensorConfig
name: point
kind: point
