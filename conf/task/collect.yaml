# Expert demonstrations: train/val from `source`, test from `target` (held-out conditions).
#   python -m gfpas task=collect preset=quick
defaults:
  - /schema/collect@_here_
  - /domain@source: source
  - /domain@target: target
  - _self_

train_episodes: ${preset.collect_train_episodes}
val_episodes: ${preset.collect_val_episodes}
test_episodes: ${preset.collect_test_episodes}
episode_s: ${preset.collect_episode_s}
episodes_per_shard: 4
workers: 2
grid_samples: 4
# Noise injected into the executed action of train/val episodes (the labels stay the expert's
# clean action); the rest of task.noise keeps its defaults (docs/driving.md).
noise:
  steering_std: ${preset.collect_steering_std}
