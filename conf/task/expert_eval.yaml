# The scripted expert over N episodes of `domain` (default source), against its bar.
#   python -m gfpas task=expert_eval task.episodes=50
defaults:
  - /schema/expert_eval@_here_
  - _self_

episodes: ${preset.expert_eval_episodes}
workers: 2
min_crash_free_pct: 95.0
max_lane_violations_per_km: 2.0
