# R = R1 − λ(R1)·R2, λ = 0 if R1 < A else μ·(R1 − A) (paper Eq. 5); R1 = −validation loss.
# A = −0.05: only the loss counts until a child's validation total MSE is 0.05 or less.
# μ = 0.01 / 50,000: past A, a new layer of 50,000 parameters must raise R1 by about 1 % of
# its margin over A (the paper's "μ = 0.01/x" with x = 50,000). No hard parameter budget.
defaults:
  - /schema/reward@_here_
  - _self_

name: paper
A: -0.05
mu: 2.0e-7
param_budget: null
budget_penalty: 1.0
collapse_penalty: 3.0
