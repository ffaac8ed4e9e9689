# gfpas: `python -m gfpas task=<name> [group=option ...] [key=value ...] [-m]`.
# `experiment` is deliberately absent from this list: `+experiment=X` adds it.
defaults:
  - config_schema
  # optimizer before task: a task may override it (task=adapt picks laplace_layer).
  - optimizer: laplace
  - task: es_bench
  - preset: quick
  - domain: source
  - model: bojarski
  - search_space: paper
  - reward: paper
  - override hydra/job_logging: gfpas
  - _self_

seed: 0

hydra:
  run:
    dir: ${paths.root_dir}/outputs/${task.name}/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: ${paths.root_dir}/multirun/${task.name}/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  callbacks:
    mlflow_sweep:
      _target_: gfpas.tracking.sweep.MlflowSweepCallback
