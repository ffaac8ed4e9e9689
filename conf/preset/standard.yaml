# quick with the two changes measured to carry most of issue 11's claims (docs/models.md,
# docs/adaptation.md): twice the demonstrations (BC ≥ 90 % crash-free on 5 of 8 trainings,
# against 1 of 8 at 80 episodes) and 20 centre episodes per adaptation iteration (a 6-episode
# mean is ±15 reward points). Everything else is quick's.
defaults:
  - quick
  - _self_

name: standard
collect_train_episodes: 160
adapt_centre_episodes: 20
