# Architecture search from demonstrations (paper Sec. 3.2): the RNN controller is trained by
# the gradient-free engine (`optimizer`, conf/optimizer/search.yaml) on R = R1 − λ(R1)·R2
# (`reward`), the child grows a layer at a time; `strategy=random` samples `search_space` and
# `strategy=evolution` runs aging evolution over it, all under the same training budget.
#   python -m gfpas task=search search_space=paper reward.param_budget=252241
defaults:
  - /schema/search@_here_
  - /task@data: collect
  - override /optimizer@_global_.optimizer: search
  - _self_

strategy: es
controller:
  hidden: 10
  layers: 3
  init_scale: 0.07
  decoding: greedy
# The ES's perturbation size adapts so that about this fraction of an iteration's perturbed
# controllers decode a child other than the centre's (gfpas.search.config.LocalityConfig).
locality:
  target: 0.5
  factor: 1.2
evolution:
  population: ${preset.search_evolution_population}
  sample: 5
child:
  epochs: ${preset.search_child_epochs}
  epochs_per_layer: ${preset.search_child_epochs_per_layer}
  train_frames: ${preset.search_child_train_frames}
  val_frames: ${preset.search_child_val_frames}
  batch_size: 64
  lr: 1.0e-3
# A successive-halving screen (gfpas.search.halving; any strategy; beyond the paper): each new
# child first trains `epochs` epochs, and only one whose screened R1 is among the best `keep`
# of the run's screened R1s so far trains in full. 0 epochs: no screen, the paper's search.
#   python -m gfpas +experiment=search_small task.halving.epochs=1 preset=quick
halving:
  epochs: 0
  keep: 0.25
child_trainings: ${preset.search_child_trainings}
max_iterations: ${preset.search_iterations}
start_depth: 1
# Decode only children that can be trained (no collapsing map, within reward.param_budget).
trainable_only: true
max_depth: null
window: 5
tolerance: 1.0e-4
patience: 1
# es: what it adds to the paper's local search (gfpas.search.loop.Exploration; all off, the
# paper's search): start from the best of `screen` controllers drawn from the initialisation,
# each at a depth drawn in 1..max depth; restart from a new screen once the search has
# converged after growth stopped; go on from a member whose child beats every child so far.
# On the surrogate benchmark (docs/search.md): screen=20 restarts=true elitist=true.
screen: 0
restarts: false
elitist: false
export_name: null
