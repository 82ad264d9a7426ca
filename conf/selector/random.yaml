# Uniform random configuration in the joint box (the paper's passive baseline).
name: random
_target_: bodyschema.selectors.random.RandomSelector
