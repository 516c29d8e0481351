# SLURM through hydra-submitit-launcher (pip install "torchrl-delight[slurm]"):
#   python train.py -m +experiment=study hydra/launcher=cluster hydra.launcher.partition=<yours>
# One CPU per run is enough: the study's networks are small and single-threaded.
defaults:
  - submitit_slurm

timeout_min: 240
cpus_per_task: 1
mem_gb: 4
nodes: 1
tasks_per_node: 1
array_parallelism: 64
