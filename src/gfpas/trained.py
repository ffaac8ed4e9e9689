"""The trained-policy stage: where the behavioural cloning a config describes keeps its
checkpoints (named by its identity), and `ensure_trained`, how every later stage gets a
trained policy: trained first (task=bc) when it has not finished."""

from __future__ import annotations

import logging
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from gfpas.identity import identity
from gfpas.stages import stage_lock

log = logging.getLogger(__name__)


# Written when a training has finished: what `ensure_trained` looks for.
RESULT_FILE = "result.json"


def state_dir_of(cfg: DictConfig) -> Path:
    """Checkpoints of the behavioural cloning `cfg` (a task=bc config) describes."""
    return Path(cfg.paths.state_dir) / "bc" / identity(cfg, ("model", "task", "seed"))


def retrain_remedy(state_dir: Path) -> str:
    """What to do about a damaged checkpoint of the training in `state_dir`."""
    return f"delete {state_dir} and this behavioural cloning is trained again from the start"


def as_bc_config(cfg: DictConfig) -> DictConfig:
    """The task=bc config of a later stage's `task.bc` (same model, seed, paths, tracking)."""
    container = OmegaConf.to_container(cfg, resolve=True)
    container["task"] = container["task"]["bc"]
    container["tracking"]["experiment"] = "bc"
    return OmegaConf.create(container)


def ensure_trained(cfg: DictConfig) -> Path:
    """The final checkpoint of the behavioural cloning `cfg` describes, trained (or its killed
    training resumed) first if it has not finished."""
    state_dir = state_dir_of(cfg)
    # Sweep jobs (evaluate in both domains, adapt's settings) often need the same training:
    # the first trains it, the others wait here rather than be refused by its run's lock.
    with stage_lock(state_dir):
        if not (state_dir / RESULT_FILE).exists():
            log.info(
                "no finished behavioural cloning of model=%s for this config in %s: running "
                "task=bc first",
                cfg.model.name,
                state_dir,
            )
            # The one task runner, as the pipeline runs it: the training is tracked as a
            # bc run of its own.
            from gfpas.tasks import run_task

            run_task(cfg)
    return state_dir / "last.ckpt"
