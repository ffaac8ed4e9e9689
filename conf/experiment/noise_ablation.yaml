# @package _global_
# Paper Sec. 4.2 / Fig. 3b: the small-network search with Laplace vs Gaussian perturbations,
# both estimator forms, over a small grid of scales (the paper picked the variance by grid
# search). The figure (reward vs iteration) is logged to the sweep's parent run.
#   python -m gfpas +experiment=noise_ablation -m
defaults:
  - override /task: search
  - override /search_space: paper

task:
  export_name: null
  child_trainings: ${preset.search_ablation_child_trainings}
  # The paper's fixed perturbation sizes: the scales compared are not adapted away.
  locality:
    factor: 1.0
reward:
  param_budget: 252241
optimizer:
  population: 2
tracking:
  experiment: noise_ablation
  description: >-
    Paper Sec. 4.2 / Fig. 3b: the small-network architecture search with Laplace against
    Gaussian perturbations, both estimators, two noise scales. The figure is an artifact of
    the sweep's parent run.

hydra:
  callbacks:
    noise_ablation_figure:
      _target_: gfpas.report.ablation_callback.NoiseAblationFigure
  sweeper:
    params:
      optimizer: laplace,gaussian
      optimizer.estimator: es,spsa
      optimizer.scale: 0.05,0.1
