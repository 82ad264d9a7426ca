# Ray (local or cluster) through hydra-ray-launcher (pip install 'bodyschema[parallel]'):
#   bodyschema-run -m experiment=fig3_baltazar hydra/launcher=ray
defaults:
  - ray

ray:
  init:
    address: null        # null starts a local Ray; 'auto' joins a running cluster
  remote:
    num_cpus: 1
