# @package _global_
# Paper Table 4's reward settings: the large network from demonstrations, adapted with reward
# on the source (S), the target (T) or both (S+T), each tested on the target test split:
#   python -m gfpas +experiment=adapt_settings -m
defaults:
  - parts/adapt_design
  - override /model: large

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
