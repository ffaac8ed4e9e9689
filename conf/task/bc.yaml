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
# cosine: Adam's rate decays from lr to 0 over all epochs (DAgger's included); the final
# weights drove better in closed loop (docs/models.md). constant: the paper's Adam.
lr_schedule: cosine
num_workers: 0
eval_episodes: ${preset.bc_eval_episodes}
# DAgger rounds after the first `epochs`: the network drives `episodes` source episodes, the
# expert labels every frame, and training goes on `epochs` more epochs on all of it.
dagger:
  rounds: ${preset.bc_dagger_rounds}
  episodes: ${preset.bc_dagger_episodes}
  epochs: 2
# Hard braking (expert brake >= 0.5) is about 1 % of the highway's frames: under plain
# shuffling the network learns to coast into the car ahead. `share` > 0 draws each epoch with
# replacement so that those frames make up that share of it (0: plain shuffling).
balance:
  label: brake
  threshold: 0.5
  share: 0.2
# Photometric augmentation (off): each training frame redrawn with a random brightness (gain),
# contrast and colour cast (tint), bounds on natural logs, and Gaussian pixel noise (0-255);
# e.g. gain=0.35 contrast=0.3 tint=0.1 noise=4. Measured on small: no better (docs/models.md).
augment:
  gain: 0.0
  contrast: 0.0
  tint: 0.0
  noise: 0.0
