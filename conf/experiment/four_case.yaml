# @package _global_
# Paper Table 3: bojarski / large × random / demonstration init, adapted in the target domain
# with Laplace noise in units of each layer's weight RMS (task=adapt's laplace_layer
# optimizer; the paper's raw Laplace(0, 0.07): optimizer=laplace task.perturbation=absolute),
# as one sweep (a parent run, four children):
#   python -m gfpas +experiment=four_case -m
defaults:
  - override /task: adapt

# The population's episodes split across both cores (the same rewards and counts as serial,
# tested in tests/test_backends.py).
evaluation:
  backend: process
  workers: 2
# The study's design at this preset (conf/preset/*.yaml, adapt_*): at standard the output
# layer alone, 16 pairs a step (docs/adaptation.md, "The four-case study on the output layer").
task:
  last_layers: ${preset.adapt_last_layers}
  action_change_pct: ${preset.adapt_action_change_pct}
optimizer:
  population: ${preset.adapt_population}
  a: ${preset.adapt_step_size}
tracking:
  experiment: four_case
  description: >-
    Paper Table 3 and Fig. 4: the four-case adaptation study. bojarski and large, each from a
    random init and from demonstrations (behavioural cloning), adapted by the gradient-free
    optimizer to the target domain; every crash and lane violation on the way is counted.
    Compare adapt/centre_reward_pct against step (iteration) across the four runs.

hydra:
  sweeper:
    params:
      model: bojarski,large
      task.init: random,demo
