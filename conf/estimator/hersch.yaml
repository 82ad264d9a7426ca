# Stochastic gradient learner of Hersch, Sauser & Billard 2008 (docs/estimators.md): fixed-length steps.
name: hersch
_target_: bodyschema.estimators.hersch.Hersch
step_length_m: 9.0e-5     # eta_l: length of the stacked link-vector step per update
step_angle_rad: 0.005     # eta_a: length of the stacked axis step per update
outlier_m: 0.5            # skip samples whose prediction error exceeds this
repeats: 4                # updates per sample
