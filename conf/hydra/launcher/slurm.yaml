# @package hydra.launcher
# Jobs of a sweep as SLURM jobs (hydra-submitit-launcher). A job that times out or is
# preempted is requeued (up to max_num_timeout times) and resumes from gfpas's own checkpoints
# under paths.state_dir, which must be on a filesystem every node shares. Set the partition and
# the sizes for your site: hydra.launcher.partition=..., docs/cluster.md.
# `hydra/launcher=submitit_local` runs the same jobs as local processes (to try it here).
defaults:
  - submitit_slurm
timeout_min: 240
cpus_per_task: 4
mem_gb: 16
max_num_timeout: 20
