# Uniform random configuration in the joint box (the paper's passive baseline).
name: random
_target_: bodyschema.selectors.random.RandomSelector
max_tries: 100            # batches of 256 draws to find a visible configuration under a camera
batch_size: 1             # configurations planned at once, each as if the ones before were observed; observed one per step
