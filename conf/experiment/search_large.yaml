# @package _global_
# The paper's large-network search: Table 1's space with no parameter budget, exported as
# model=searched_large_<strategy>.
#   python -m gfpas +experiment=search_large
defaults:
  - override /task: search
  - override /search_space: paper

task:
  export_name: searched_large_${task.strategy}
  # The report's "large" network (Table 2's row and the four-case study's).
  export_paper_network: large
tracking:
  experiment: search_large
  description: >-
    Paper Table 2 (searched large network): architecture search over Table 1's space with no
    parameter budget.
