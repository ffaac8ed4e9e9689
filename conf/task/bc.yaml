# Behavioural cloning of `model` on the demonstrations `data` describes (collected if missing),
# then `eval_episodes` driven closed-loop in `domain`.
#   python -m gfpas task=bc model=bojarski preset=quick
defaults:
  - /schema/bc@_here_
  - /task@data: collect
  - _self_

epochs: ${preset.bc_epochs}
batch_size: 64
lr: 1.0e-3
num_workers: 0
eval_episodes: ${preset.bc_eval_episodes}
