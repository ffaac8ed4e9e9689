# The paper's perturbations: Laplace(0, b = 0.07) (Sec. 4.2, 4.3).
defaults:
  - /schema/optimizer@_here_
  - _self_

noise: laplace
scale: 0.07
