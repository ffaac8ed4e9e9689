# Architecture search's default (task=search selects it): small Laplace perturbations, so a
# perturbed controller decodes a child one or two decisions away from the centre's (a local
# search, not random sampling), and SGD on centred ranks, so neither a penalty's size
# (−1 to −80 for an over-budget child, −3 for a collapsing one, against an R1 spread of
# ≈ 0.01) nor Adam's per-weight normalisation sets the step. Sizes measured by
# benchmarks/search_strategies.py (docs/search.md). The paper's noise: optimizer=laplace.
defaults:
  - /schema/optimizer@_here_
  - _self_

noise: laplace
scale: 0.005
c: 1.0
gamma: 0.0
population: 8
step: sgd
a: 0.001
alpha: 0.0
fitness_shaping: centered_rank
