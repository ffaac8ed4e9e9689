# The paper's scale (hours to days on a cluster; see README for the expected cost).
defaults:
  - /schema/preset@_here_
  - _self_

name: paper
es_iterations: 5000
es_dim: 1000000
collect_train_episodes: 1300
collect_val_episodes: 110
collect_test_episodes: 110
collect_episode_s: 300.0
collect_steering_std: 0.1
expert_eval_episodes: 500
bc_epochs: 20
evaluate_episodes: 200
bc_eval_episodes: 50
bc_dagger_rounds: 2
bc_dagger_episodes: 100
search_child_trainings: 1000
search_ablation_child_trainings: 1000
search_evolution_population: 20
search_iterations: 2000
search_child_epochs: 20
# "Starting from 20 epochs (depending on which layer we are at)": 5 more per layer is our
# reading; the paper gives no number.
search_child_epochs_per_layer: 5
# At the paper's scale the children train on the whole train / val splits.
search_child_train_frames: null
search_child_val_frames: null
adapt_iterations: 2000
adapt_episode_s: 300.0
adapt_centre_episodes: 10
# The adaptation studies adapt every layer at the optimizer's own scale, 4 pairs a step of
# task=adapt's step size (conf/optimizer/laplace_layer.yaml).
adapt_last_layers: null
adapt_action_change_pct: null
adapt_population: 4
adapt_step_size: 0.04
