# Exported by task=search (es, preset quick, run 5433e48f3ebd43b0ba2658ec8fbf93f3): reward -0.02507, R1 -0.02486
defaults:
  - /schema/model@_here_
  - _self_

name: quick_searched_large_es
search_space: paper
conv:
- filter_height: 5
  filter_width: 7
  stride_height: 1
  stride_width: 2
  filters: 32
  max_pool: 3
  dropout_keep: 0.7
- filter_height: 5
  filter_width: 7
  stride_height: 1
  stride_width: 2
  filters: 32
  max_pool: 3
  dropout_keep: 0.7
fc: []
outputs: 3
