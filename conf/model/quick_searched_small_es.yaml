# Exported by task=search (es, preset quick, run 2d8e3623122b4ffa88cffefbf5626bee): reward -0.02295, R1 -0.02278
defaults:
  - /schema/model@_here_
  - _self_

name: quick_searched_small_es
search_space: paper
conv:
- filter_height: 5
  filter_width: 5
  stride_height: 2
  stride_width: 2
  filters: 32
  max_pool: 2
  dropout_keep: 0.7
- filter_height: 5
  filter_width: 5
  stride_height: 2
  stride_width: 2
  filters: 32
  max_pool: 2
  dropout_keep: 0.7
fc: []
outputs: 3
