# A trained policy driven closed-loop in `domain` for `episodes` seeded episodes: reward %,
# crash-free %, crashes/km and lane violations/km to MLflow (and per road and condition), every
# episode in episodes.csv, the first `gif_episodes` episodes as GIFs under the run's episodes/.
# The policy: `policy` (a BehaviouralCloning checkpoint, or
# an MLflow model URI runs:/<id>/policy or models:/<name>/<version>), or when null bc's
# checkpoint of `model` (trained first if missing).
#   python -m gfpas task=evaluate model=bojarski domain=target task.episodes=50
#   python -m gfpas task=evaluate domain=target task.policy=state/adapt/<hash>/policy.ckpt
#   python -m gfpas task=evaluate domain=target task.policy=models:/large-adapted-T/1
defaults:
  - /schema/evaluate@_here_
  - /task@bc: bc
  - _self_

policy: null
episodes: ${preset.evaluate_episodes}
gif_episodes: 1
gif_fps: 5
