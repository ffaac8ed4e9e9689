# A small space for tests and smoke runs: few choices, small layers.
defaults:
  - /schema/search_space@_here_
  - _self_

name: tiny
conv:
  filter_height: [3, 5]
  filter_width: [3, 5]
  stride_height: [2, 3]
  stride_width: [2, 3]
  filters: [4, 8]
  max_pool: [1, 2]
  dropout_keep: [0.7, 1.0]
fc:
  units: [8, 16]
  dropout_keep: [0.7, 1.0]
max_conv_layers: 3
max_fc_layers: 2
