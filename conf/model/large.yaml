# Stand-in for the paper's large searched network (its layers appear only in a figure):
# an architecture inside Table 1 with 2,199,123 parameters (the paper's: 2,198,723).
# Dropout (keep 0.7) after every convolution, as small has: at preset=standard it drove 88 and
# 98 % of 50 source episodes crash-free at seeds 0 and 1, against 80 and 86 with dropout after
# the first convolution only (docs/models.md).
defaults:
  - /schema/model@_here_
  - _self_

name: large
search_space: paper
conv:
- filter_height: 3
  filter_width: 5
  stride_height: 2
  stride_width: 2
  filters: 64
  max_pool: 1
  dropout_keep: 0.7
- filter_height: 5
  filter_width: 3
  stride_height: 1
  stride_width: 1
  filters: 16
  max_pool: 2
  dropout_keep: 0.7
- filter_height: 5
  filter_width: 5
  stride_height: 2
  stride_width: 1
  filters: 64
  max_pool: 1
  dropout_keep: 0.7
- filter_height: 3
  filter_width: 3
  stride_height: 1
  stride_width: 2
  filters: 128
  max_pool: 1
  dropout_keep: 0.7
fc:
- units: 256
  dropout_keep: 0.7
- units: 64
  dropout_keep: 1.0
outputs: 3
paper_network: large
