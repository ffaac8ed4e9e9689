# The gradient-free engine on a standard objective. Compare noises and estimators with
#   python -m gfpas task=es_bench -m optimizer=laplace,gaussian,rademacher optimizer.estimator=spsa,es
defaults:
  - /schema/es_bench@_here_
  - _self_

objective: sphere          # sphere | rosenbrock | noisy_quadratic
dim: ${preset.es_dim}
iterations: ${preset.es_iterations}
checkpoint_every: 10
