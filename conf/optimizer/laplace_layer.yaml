# Adaptation's default (task=adapt selects it): Laplace noise in units of each layer's weight
# RMS (task.perturbation=layer_relative), SGD on centred ranks so neither a penalty's size nor
# Adam's per-weight normalisation turns a noisy estimate into a full step. Measured on the
# quick bojarski BC policy (benchmarks/perturbation_size.py): scale 0.1 moves a perturbed
# policy's steering / throttle / brake by 1.1 / 2.0 / 3.2 % of their range (the paper's raw
# Laplace(0, 0.07): 39 / 51 / 31 %), and one update moves the weights by 4 % of their layer's
# RMS (Adam's first step in raw units: 32 %). The paper's noise: optimizer=laplace
# task.perturbation=absolute.
defaults:
  - /schema/optimizer@_here_
  - _self_

noise: laplace
scale: 0.1
population: 4
step: sgd
a: 0.04
gamma: 0.0
fitness_shaping: centered_rank
