# Slurm cluster through hydra-submitit-launcher (pip install -e '.[slurm]'  # in the bodyschema checkout):
#   bodyschema-run -m experiment=fig4_arm12 hydra/launcher=slurm hydra.launcher.partition=cpu
# One job per run; a run needs one CPU and well under a GB.
defaults:
  - submitit_slurm

partition: null          # your cluster's partition (null: the cluster default)
timeout_min: 60          # per job; the longest preset run (fig4 arm12 RLS+DIRECT-L) takes ~10 s here
cpus_per_task: 1
mem_gb: 2
tasks_per_node: 1
nodes: 1
array_parallelism: 256   # Slurm array jobs running at once
