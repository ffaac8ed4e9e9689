# Minutes on a 2-core laptop.
defaults:
  - /schema/preset@_here_
  - _self_

name: quick
es_iterations: 300
es_dim: 1000
collect_train_episodes: 80
collect_val_episodes: 8
collect_test_episodes: 12
collect_episode_s: 40.0
collect_steering_std: 0.1
expert_eval_episodes: 50
bc_epochs: 6
evaluate_episodes: 50
bc_eval_episodes: 10
bc_dagger_rounds: 0
bc_dagger_episodes: 16
search_child_trainings: 20
search_ablation_child_trainings: 8
search_evolution_population: 10
search_iterations: 40
search_child_epochs: 4
# Every child 4 epochs: quick's deep children already take minutes each (docs/search.md).
search_child_epochs_per_layer: 0
search_child_train_frames: 800
search_child_val_frames: 400
adapt_iterations: 15
adapt_episode_s: 20.0
adapt_centre_episodes: 6
# The adaptation studies adapt every layer at the optimizer's own scale, 4 pairs a step of
# task=adapt's step size (conf/optimizer/laplace_layer.yaml).
adapt_last_layers: null
adapt_action_change_pct: null
adapt_population: 4
adapt_step_size: 0.04
