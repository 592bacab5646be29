# Slurm through submitit (pip install -e ".[launchers]"). Adjust partition/time for your cluster.
defaults:
  - submitit_slurm
timeout_min: 1440
cpus_per_task: 2
tasks_per_node: 1
mem_gb: 8
nodes: 1
