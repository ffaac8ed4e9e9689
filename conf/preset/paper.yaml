# The paper's scale (hours to days on a cluster; see README for the expected cost).
defaults:
  - /schema/preset@_here_
  - _self_

name: paper
es_iterations: 5000
es_dim: 1000000
