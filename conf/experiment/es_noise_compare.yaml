# @package _global_
# Noises × estimators on the engine's bench objectives, as one sweep:
#   python -m gfpas +experiment=es_noise_compare -m
# Each job is a child of the sweep's parent run in experiment `es_noise_compare`.
defaults:
  - override /task: es_bench

tracking:
  experiment: es_noise_compare
  description: >-
    The gradient-free engine's noises (Laplace, Gaussian, Rademacher) and estimators (two-
    sided SPSA, Salimans-style ES) on its bench objectives.

hydra:
  sweeper:
    params:
      optimizer: laplace,gaussian,rademacher
      optimizer.estimator: spsa,es
      task.objective: sphere,noisy_quadratic
