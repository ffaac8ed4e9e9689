# Exported by task=search (random, preset quick, run 1a1146a5ef454b6c98c828af126fb898): reward -0.02298, R1 -0.02170
defaults:
  - /schema/model@_here_
  - _self_

name: quick_searched_small_random
search_space: paper
conv:
- filter_height: 7
  filter_width: 7
  stride_height: 1
  stride_width: 3
  filters: 128
  max_pool: 1
  dropout_keep: 0.3
- filter_height: 7
  filter_width: 7
  stride_height: 1
  stride_width: 1
  filters: 16
  max_pool: 1
  dropout_keep: 1.0
- filter_height: 7
  filter_width: 7
  stride_height: 2
  stride_width: 2
  filters: 16
  max_pool: 2
  dropout_keep: 0.3
fc:
- units: 32
  dropout_keep: 0.7
- units: 64
  dropout_keep: 1.0
- units: 64
  dropout_keep: 1.0
- units: 128
  dropout_keep: 1.0
outputs: 3
