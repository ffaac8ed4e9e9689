# A few-thousand-parameter network for tests and smoke runs.
defaults:
  - /schema/model@_here_
  - _self_

name: tiny
search_space: null
conv:
- {filter_height: 5, filter_width: 5, stride_height: 3, stride_width: 3, filters: 8, max_pool: 1, dropout_keep: 1.0}
- {filter_height: 3, filter_width: 3, stride_height: 2, stride_width: 2, filters: 8, max_pool: 2, dropout_keep: 1.0}
fc:
- {units: 16, dropout_keep: 1.0}
outputs: 3
