# Sweeps on Ray (extra: pip install 'jaxwheel[ray]'): one Ray task per sweep job, through
# jaxwheel's own launcher (hydra_plugins/jaxwheel_ray_launcher; docs/experiments.md says why
# not hydra-ray-launcher).
#   jaxwheel-evaluate -m +experiment=gamma_sweep hydra/launcher=ray                  # this machine
#   jaxwheel-evaluate -m +experiment=barn_cluster hydra/launcher=ray hydra.launcher.address=auto
# Values mirror RayLauncherConf (hydra_plugins/jaxwheel_ray_launcher/ray_launcher.py).
defaults:
  - jaxwheel_ray
  - _self_

address: local          # local: a new one-node instance on 127.0.0.1, stopped at the end; auto: join this node's cluster; ray://host:10001
num_cpus: null          # CPUs of a local instance (null = all of this machine)
cpus_per_job: 1         # Ray CPUs per job, and its XLA/BLAS threads
memory_gb: null         # Ray memory reserved per job (GB), for packing; null = none
start_timeout_s: 300   # how long a local instance may take to come up
