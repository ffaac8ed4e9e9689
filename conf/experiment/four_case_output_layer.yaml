# @package _global_
# The four-case study (experiment four_case: bojarski / large × random / demonstration init,
# adapted in the target domain) adapting only each policy's output layer, with 16 pairs a step
# and the noise calibrated to move the starting policy's actions by 3.4 % of their range.
# Why these values, and what they did at standard (seed 0, 20 and 30 iterations):
# docs/adaptation.md, "The four-case study on the output layer". They are standard's own
# adaptation design (conf/preset/standard.yaml), so there `four_case` is this study; this
# experiment brings the design to any other preset:
#   python -m gfpas +experiment=four_case_output_layer preset=quick -m
defaults:
  - four_case
  - _self_

task:
  last_layers: 1
  action_change_pct: 3.4
# Four times the default pairs average the estimate over four times the noise, so its step is
# about a third as long (docs/adaptation.md, "More members per step"); a = 0.12 gives the
# length back.
optimizer:
  population: 16
  a: 0.12
tracking:
  experiment: four_case_output_layer
  description: >-
    The four-case study (paper Table 3) adapting only the output layer of each policy:
    bojarski and large, each from a random init and from demonstrations, adapted by the
    gradient-free optimizer to the target domain; every crash and lane violation counted.
