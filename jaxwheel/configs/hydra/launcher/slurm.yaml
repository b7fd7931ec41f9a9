# A Slurm cluster via hydra-submitit-launcher (extra: pip install 'jaxwheel[slurm]'):
#   jaxwheel-evaluate -m hydra/launcher=slurm +experiment=gamma_sweep hydra.launcher.partition=cpu
# One Slurm array task per sweep point. Each job's XLA/BLAS threads = the CPUs Slurm gave it
# (SLURM_CPUS_PER_TASK, read by jaxwheel.sweeps.job_threads before jax is imported), so
# cpus_per_task=4 gives 4 threads. hydra/launcher=submitit_local runs the same jobs through
# submitit's local executor (one process per job, threads from JAXWHEEL_THREADS, default 1).
defaults:
  - submitit_slurm
  - _self_

timeout_min: 60
cpus_per_task: 1
tasks_per_node: 1
mem_gb: 4
nodes: 1
partition: null
array_parallelism: 64   # max Slurm array tasks running at once
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
