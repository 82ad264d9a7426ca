# Plain stochastic gradient on the twist parameters: x <- x + eta H^T e, axes renormalised.
name: sgd
_target_: bodyschema.estimators.sgd.SGD
learning_rate: 0.5
outlier_m: 0.5
