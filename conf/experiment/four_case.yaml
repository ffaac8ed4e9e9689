# @package _global_
# Paper Table 3: bojarski / large × random / demonstration init, adapted in the target domain
# with Laplace noise in units of each layer's weight RMS (task=adapt's laplace_layer
# optimizer; the paper's raw Laplace(0, 0.07): optimizer=laplace task.perturbation=absolute),
# as one sweep (a parent run, four children):
#   python -m gfpas +experiment=four_case -m
defaults:
  - parts/adapt_design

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
