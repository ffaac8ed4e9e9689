# quick with the changes measured to help at quick's scale (docs/models.md,
# docs/adaptation.md): twice the demonstrations (BC ≥ 90 % crash-free in 5 of 8 trainings
# at quick's other sizes, against 1 of 8 at 80 episodes; at standard, seed 0, 1 of the 3
# models in the report's store, docs/models.md), 20 centre episodes per
# adaptation iteration (a 6-episode mean is ±15 reward points), and the adaptation studies'
# design measured at standard: the output layer alone, its noise calibrated to move the
# starting policy's actions by 3.4 % of their range, 16 antithetic pairs a step at three times
# the step size (docs/adaptation.md, "The four-case study on the output layer"), for 50
# iterations (bojarski's case (2) converged at iteration 49 at seed 0 and 36 at seed 1; at 30
# it had not: docs/adaptation.md, "The same bojarski given 50 iterations"). Its
# demonstrations inject twice quick's steering noise (σ 0.2): bojarski and small at seeds 0
# and 1 and large at seed 0 drove 94-100 % of their 50 source episodes crash-free, against
# 86-96 % at 0.1 (docs/models.md, "Twice the steering noise").
defaults:
  - quick
  - _self_

name: standard
collect_train_episodes: 160
collect_steering_std: 0.2
adapt_centre_episodes: 20
adapt_iterations: 50
adapt_last_layers: 1
adapt_action_change_pct: 3.4
adapt_population: 16
adapt_step_size: 0.12
