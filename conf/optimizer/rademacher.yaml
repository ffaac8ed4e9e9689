# Spall's ±s perturbations: the only noise here for which the paper's Eq. 4 (estimator=spsa)
# has a finite mean and variance.
defaults:
  - /schema/optimizer@_here_
  - _self_

noise: rademacher
scale: 0.1
