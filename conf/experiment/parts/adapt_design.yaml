# @package _global_
# Not a study of its own (conf/experiment/parts/ holds what the studies share).
# The adaptation studies' shared part (four_case and adapt_settings include it): task=adapt
# with the design of the preset (conf/preset/*.yaml, adapt_*): at standard the output layer
# alone, 16 pairs a step (docs/adaptation.md, "The four-case study on the output layer");
# elsewhere task=adapt's own defaults.
defaults:
  - override /task: adapt

# The population's episodes split across both cores (the same rewards and counts as serial,
# tested in tests/test_backends.py).
evaluation:
  backend: process
  workers: 2
task:
  last_layers: ${preset.adapt_last_layers}
  action_change_pct: ${preset.adapt_action_change_pct}
optimizer:
  population: ${preset.adapt_population}
  a: ${preset.adapt_step_size}
