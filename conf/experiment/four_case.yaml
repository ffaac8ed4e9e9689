# @package _global_
# Paper Table 3: bojarski / large × random / demonstration init, adapted in the target domain
# with Laplace noise in units of each layer's weight RMS (task=adapt's laplace_layer
# optimizer; the paper's raw Laplace(0, 0.07): optimizer=laplace task.perturbation=absolute),
# as one sweep (a parent run, four children):
#   python -m gfpas +experiment=four_case -m
defaults:
  - override /task: adapt

# The population's episodes split across both cores (values identical to serial, tested).
evaluation:
  backend: process
  workers: 2
tracking:
  experiment: four_case

hydra:
  sweeper:
    params:
      model: bojarski,large
      task.init: random,demo
