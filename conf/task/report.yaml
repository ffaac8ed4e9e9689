# The paper's Tables 2-5, the search comparison and the plots, from the MLflow store's runs
# at this preset and `seed` (the search comparison: of every seed), beside the paper's figures.
#   python -m gfpas task=report preset=quick
defaults:
  - /schema/report@_here_
  - _self_

output_dir: ${paths.root_dir}/docs/report/${preset.name}
reward_window: 10
