# Minutes on a 2-core laptop.
defaults:
  - /schema/preset@_here_
  - _self_

name: quick
es_iterations: 300
es_dim: 1000
