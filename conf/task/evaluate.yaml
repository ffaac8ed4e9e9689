# A trained policy driven closed-loop in `domain` for `episodes` seeded episodes: reward %,
# crash-free %, crashes/km and lane violations/km to MLflow, the first `gif_episodes` episodes
# as GIFs under the run's episodes/. The policy: `checkpoint` (any BehaviouralCloning
# checkpoint), or when null bc's checkpoint of `model` (trained first if missing).
#   python -m gfpas task=evaluate model=bojarski domain=target task.episodes=50
#   python -m gfpas task=evaluate domain=target task.checkpoint=state/adapt/<hash>/policy.ckpt
defaults:
  - /schema/evaluate@_here_
  - /task@bc: bc
  - _self_

checkpoint: null
episodes: ${preset.evaluate_episodes}
gif_episodes: 1
gif_fps: 5
