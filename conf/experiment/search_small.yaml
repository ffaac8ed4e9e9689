# @package _global_
# The paper's small-network search: Table 1's space, never more than PilotNet's 252,241
# parameters (a hard budget), exported as model=searched_small_<strategy>.
#   python -m gfpas +experiment=search_small                     # RNN controller + ES
#   python -m gfpas +experiment=search_small task.strategy=random # the baseline, same budget
defaults:
  - override /task: search
  - override /search_space: paper

task:
  export_name: searched_small_${task.strategy}
  # The report's "small" network (Table 2's row).
  export_paper_network: small
reward:
  param_budget: 252241
tracking:
  experiment: search_small
  description: >-
    Paper Table 2 (searched small network): architecture search under PilotNet's
    252,241-parameter budget, the RNN controller trained by the gradient-free optimizer,
    against random search at the same budget of child trainings.
