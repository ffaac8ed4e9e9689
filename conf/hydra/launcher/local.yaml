# @package hydra.launcher
# Jobs of a sweep in local processes, one per core. Needs the dev extra (hydra-joblib-launcher).
defaults:
  - joblib
n_jobs: 2
