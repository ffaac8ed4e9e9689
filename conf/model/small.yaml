# Stand-in for the paper's small searched network (its layers appear only in a figure):
# an architecture inside Table 1 with 228,235 parameters (the paper's: 228,227).
defaults:
  - /schema/model@_here_
  - _self_

name: small
search_space: paper
conv:
- filter_height: 3
  filter_width: 5
  stride_height: 2
  stride_width: 2
  filters: 32
  max_pool: 2
  dropout_keep: 0.7
- filter_height: 5
  filter_width: 5
  stride_height: 1
  stride_width: 1
  filters: 24
  max_pool: 1
  dropout_keep: 0.7
- filter_height: 5
  filter_width: 3
  stride_height: 2
  stride_width: 2
  filters: 16
  max_pool: 2
  dropout_keep: 0.7
fc:
- units: 512
  dropout_keep: 0.5
- units: 32
  dropout_keep: 1.0
- units: 128
  dropout_keep: 1.0
outputs: 3
paper_network: small
