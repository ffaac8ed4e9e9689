# @package _global_
# Noises × estimators on the engine's bench objectives, as one sweep:
#   python -m gfpas +experiment=es_noise_compare -m
# Each job is a child of the sweep's parent run in experiment `es_noise_compare`.
defaults:
  - override /task: es_bench

tracking:
  experiment: es_noise_compare

hydra:
  sweeper:
    params:
      optimizer: laplace,gaussian,rademacher
      optimizer.estimator: spsa,es
      task.objective: sphere,noisy_quadratic
