# @package _global_
# Paper Table 4's reward settings: the large network from demonstrations, adapted with reward
# on the source (S), the target (T) or both (S+T), each tested on the target test split:
#   python -m gfpas +experiment=adapt_settings -m
defaults:
  - override /task: adapt
  - override /model: large

# The population's episodes split across both cores (the same rewards and counts as serial,
# tested in tests/test_backends.py).
evaluation:
  backend: process
  workers: 2
# The study's design at this preset (conf/preset/*.yaml, adapt_*): at standard the output
# layer alone, 16 pairs a step (docs/adaptation.md, "The four-case study on the output layer").
task:
  last_layers: ${preset.adapt_last_layers}
  action_change_pct: ${preset.adapt_action_change_pct}
optimizer:
  population: ${preset.adapt_population}
  a: ${preset.adapt_step_size}
tracking:
  experiment: adapt_settings
  description: >-
    Paper Tables 4-5: the large network from demonstrations adapted with reward on the source
    (S), the target (T) or both (S+T), each tested on the target test split (MSE per control,
    closed-loop reward) and on a scene where braking is right.

hydra:
  sweeper:
    params:
      task.reward_on: "[source],[target],[source,target]"
