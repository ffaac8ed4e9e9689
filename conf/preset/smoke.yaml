# Seconds: what the tests and CI run.
defaults:
  - /schema/preset@_here_
  - _self_

name: smoke
es_iterations: 20
es_dim: 10
