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
# DAgger rounds after the first `epochs`: the network drives `episodes` source episodes, the
# expert labels every frame, and training goes on `epochs` more epochs on all of it.
dagger:
  rounds: ${preset.bc_dagger_rounds}
  episodes: ${preset.bc_dagger_episodes}
  epochs: 2
