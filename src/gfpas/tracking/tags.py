"""Every MLflow tag gfpas sets, named once: the tasks and tracking set them, the report and
the reuse test read them by these names."""

from __future__ import annotations

# The noise-ablation study (conf/experiment/noise_ablation.yaml), which the report keeps apart
# from the searches proper.
NOISE_ABLATION_STUDY = "noise_ablation"

TASK = "gfpas.task"  # the task a run ran (task.name)
PRESET = "gfpas.preset"  # the preset it ran at
MODEL = "gfpas.model"  # the model config's name
PAPER_NETWORK = "gfpas.model.paper_network"  # the paper's network it is in the report
SEARCHED_BY = "gfpas.model.searched_by"  # the search run that exported the model config
DATASET = "gfpas.dataset"  # the demonstrations' directory name (their identity)
STUDY = "gfpas.study"  # the MLflow experiment a study logs to (tracking.experiment)
ROLE = "gfpas.role"  # 'sweep' on a sweep's parent run
RESUMED_FROM_RUN = "gfpas.resumed_from_run"  # the run a resumed run took over
NOISE = "gfpas.noise"  # the optimizer's noise
ESTIMATOR = "gfpas.estimator"  # the optimizer's estimator
CONFIG_HASH = "gfpas.config_hash"  # what a run computes (the reuse test)
REWARD_ON = "gfpas.reward_on"  # an adaptation's reward setting (S, T, S+T)
POLICY_SOURCE = "gfpas.policy_source"  # where an evaluated policy came from (bc, file, registry)
OVERRIDES = "gfpas.overrides"  # the command line's overrides
INIT = "gfpas.init"  # an adaptation's start (demo, random)
HOST = "gfpas.host"  # the host of a sweep's parent process
DOMAIN = "gfpas.domain"  # the domain driven
SWEEP_JOB = "gfpas.sweep_job"  # a sweep job's number
SWEEP_DIR = "gfpas.sweep_dir"  # a sweep's output directory
STEP = "gfpas.step"  # the optimizer's step rule
SEARCH_SPACE = "gfpas.search_space"  # a search's space
POLICY = "gfpas.policy"  # an evaluated policy's path or URI
OBJECTIVE = "gfpas.objective"  # es_bench's objective
NOISE_SCALE = "gfpas.noise_scale"  # the optimizer's noise scale
GIT_DIRTY = "gfpas.git_dirty"  # whether the checkout had local changes
ARCH = "gfpas.arch"  # the digest of a BC model's ArchSpec
PID = "gfpas.pid"  # the process id of a sweep's parent
SEARCH_STRATEGY = "gfpas.search.strategy"  # a search's strategy (es, random, evolution)
# A search's successive-halving screen ("1 epochs, keep 0.25"); absent: none.
SEARCH_HALVING = "gfpas.search.halving"
SEARCH_BEST_ARCH = "gfpas.search.best_arch"  # a search's best child
SEARCH_CURRENT_ARCH = "gfpas.search.current_arch"  # the centre's child at the latest iteration


def model_tags(model) -> dict[str, str]:
    """The tags that name a run's `model` config: its name, and where set, the paper's network
    it is (model.paper_network) and the search that exported it (model.searched_by)."""
    labels = {PAPER_NETWORK: model.get("paper_network"), SEARCHED_BY: model.get("searched_by")}
    return {MODEL: str(model.name), **{k: str(v) for k, v in labels.items() if v is not None}}
