# Uniform random configuration in the joint box (the paper's passive baseline).
name: random
_target_: bodyschema.selectors.random.RandomSelector
max_tries: 100            # batches of 256 draws to find a visible configuration under a camera
