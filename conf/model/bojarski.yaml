# PilotNet (Bojarski et al. 2016): 252,241 parameters on 66x200x3 with 3 outputs. Its 36/48
# filters and 100/50/10 units lie outside Table 1, so it names no search space.
defaults:
  - /schema/model@_here_
  - _self_

name: bojarski
search_space: null
conv:
- filter_height: 5
  filter_width: 5
  stride_height: 2
  stride_width: 2
  filters: 24
  max_pool: 1
  dropout_keep: 1.0
- filter_height: 5
  filter_width: 5
  stride_height: 2
  stride_width: 2
  filters: 36
  max_pool: 1
  dropout_keep: 1.0
- filter_height: 5
  filter_width: 5
  stride_height: 2
  stride_width: 2
  filters: 48
  max_pool: 1
  dropout_keep: 1.0
- filter_height: 3
  filter_width: 3
  stride_height: 1
  stride_width: 1
  filters: 64
  max_pool: 1
  dropout_keep: 1.0
- filter_height: 3
  filter_width: 3
  stride_height: 1
  stride_width: 1
  filters: 64
  max_pool: 1
  dropout_keep: 1.0
fc:
- units: 100
  dropout_keep: 1.0
- units: 50
  dropout_keep: 1.0
- units: 10
  dropout_keep: 1.0
outputs: 3
paper_network: bojarski
