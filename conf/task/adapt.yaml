# Safe policy adaptation (paper Sec. 3.3): `model`'s weights, from behavioural cloning
# (init=demo, trained first if needed) or fresh (init=random), optimised by `optimizer` on the
# driving reward in reward_on's domains: [target] (T), [source] (S) or [source, target] (S+T).
#   python -m gfpas task=adapt model=bojarski task.init=demo
defaults:
  - /schema/adapt@_here_
  - /task@bc: bc
  - override /optimizer@_global_.optimizer: laplace_layer
  - _self_

init: demo
reward_on: [target]
episodes_per_member: 1
centre_episodes: ${preset.adapt_centre_episodes}
perturbation: layer_relative
# null: every layer adapted (the paper). N: only the policy's last N layers; the rest keep the
# starting weights (a smaller search for the same episodes). N=1 at standard, measured on
# three bojarski seeds and one large seed, is in docs/adaptation.md ("The output layer
# alone"); too few seeds, and not the paper's, so the default stays every layer.
last_layers: null
# null: optimizer.scale as configured. A percentage (e.g. 3.5): the noise scale is calibrated
# at the start so perturbed copies of the starting policy move its actions by that share of
# their range (the same layer-relative scale moves large's actions 2-5x less than bojarski's).
action_change_pct: null
calibration_frames: 32
episode_s: ${preset.adapt_episode_s}
iterations: ${preset.adapt_iterations}
convergence:
  level: 100.0
  tolerance: 5.0
  window: 20
stop_at_convergence: true
# A step after which the centre drives worse (by more than `tolerance` reward points) is taken
# back, and the step size multiplied by `shrink` (adapt/config.py). enabled=false keeps every
# step, as the paper's loop does.
safeguard:
  enabled: true
  tolerance: 0.0
  # > 0: a step is kept only when the centre drives at least this many points better (the
  # other side of the same threshold as `tolerance`; one of the two must be 0). With a margin
  # most steps are taken back, so they are tried again at full length (shrink 1) along new
  # directions. Measured at quick over 3 seeds (docs/adaptation.md); 0 and 0.5: the plain
  # safeguard of the quick report before adccbb6.
  margin: 3.0
  # > 0 (compare=paired): the step must also gain more than this many standard errors of the
  # episode-by-episode differences, and more than 0. margin=0 errors=1 is a bar that shrinks
  # where the two centres drive most episodes alike, as near convergence (docs/adaptation.md,
  # "A margin in standard errors"); measured at standard on bojarski's seeds 0 and 1 and
  # large's seed 0 (bojarski converged at 31 instead of 49, then at 40 instead of 36; large
  # under neither): not better on that evidence, so not the default.
  errors: 0.0
  shrink: 1.0
  # After a step kept: step size × grow, up to the schedule's (1: it only shrinks).
  grow: 1.0
  # paired: "worse" than the centre kept last, both driven on the same fresh episodes each
  # iteration. fixed: on the centre's fixed episodes, against the best centre kept so far.
  compare: paired
rollout: lockstep
scene_condition: rain_night
