# Seconds: what the tests and CI run.
defaults:
  - /schema/preset@_here_
  - _self_

name: smoke
es_iterations: 20
es_dim: 10
collect_train_episodes: 2
collect_val_episodes: 1
collect_test_episodes: 1
collect_episode_s: 4.0
collect_steering_std: 0.1
expert_eval_episodes: 4
bc_epochs: 2
evaluate_episodes: 2
bc_eval_episodes: 1
bc_dagger_rounds: 0
bc_dagger_episodes: 1
search_child_trainings: 3
search_ablation_child_trainings: 2
search_evolution_population: 2
search_iterations: 6
search_child_epochs: 1
search_child_epochs_per_layer: 0
search_child_train_frames: 64
search_child_val_frames: 32
adapt_iterations: 2
adapt_episode_s: 2.0
adapt_centre_episodes: 1
# The adaptation studies adapt every layer at the optimizer's own scale, 4 pairs a step of
# task=adapt's step size (conf/optimizer/laplace_layer.yaml).
adapt_last_layers: null
adapt_action_change_pct: null
adapt_population: 4
adapt_step_size: 0.04
