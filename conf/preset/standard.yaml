# quick with the two changes measured to help bojarski and small (docs/models.md,
# docs/adaptation.md): twice the demonstrations (BC ≥ 90 % crash-free in 5 of 8 trainings
# there, 0 of 3 in standard's own run, against 1 of 8 at 80 episodes) and 20 centre episodes
# per adaptation iteration (a 6-episode mean is ±15 reward points). Everything else is
# quick's. Measured at seed 0 (docs/report/standard): both demonstration-initialised
# adaptations crash a third as often as random ones or less.
defaults:
  - quick
  - _self_

name: standard
collect_train_episodes: 160
adapt_centre_episodes: 20
