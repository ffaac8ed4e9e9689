# Paper Table 1, verbatim. Dropout values are keep probabilities (1.0 = no dropout).
defaults:
  - /schema/search_space@_here_
  - _self_

name: paper
conv:
  filter_height: [1, 3, 5, 7]
  filter_width: [1, 3, 5, 7]
  stride_height: [1, 2, 3]
  stride_width: [1, 2, 3]
  filters: [16, 24, 32, 64, 128, 256]
  max_pool: [1, 2, 3]
  dropout_keep: [0.3, 0.5, 0.7, 1.0]
fc:
  units: [8, 16, 32, 64, 128, 256, 512]
  dropout_keep: [0.3, 0.5, 0.7, 1.0]
max_conv_layers: 8
max_fc_layers: 4
