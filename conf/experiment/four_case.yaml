# @package _global_
# Paper Table 3: bojarski / large × random / demonstration init, adapted in the target domain
# with Laplace(0, 0.07) perturbations, as one sweep (a parent run, four children):
#   python -m gfpas +experiment=four_case -m
defaults:
  - override /task: adapt
  - override /optimizer: laplace

optimizer:
  population: 4
tracking:
  experiment: four_case

hydra:
  sweeper:
    params:
      model: bojarski,large
      task.init: random,demo
