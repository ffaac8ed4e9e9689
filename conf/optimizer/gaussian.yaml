# Gaussian perturbations. σ = 0.1 gives about the same spread as Laplace(0, 0.07), whose
# standard deviation is 0.07·√2 ≈ 0.099; the paper chose the variance by grid search.
defaults:
  - /schema/optimizer@_here_
  - _self_

noise: gaussian
scale: 0.1
