"""The Hydra application behind `python -m gfpas`.

It lives in an importable module (not `__main__`) so that launcher workers, which unpickle the
task function, import it and with it the resolvers and schemas below.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from gfpas import schema
from gfpas.output import configure_output
from gfpas.tasks import run_task
from gfpas.tracking.store import checkout_root, project_root

log = logging.getLogger(__name__)

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"

# highway-env renders through pygame: "dummy" silently draws all-black frames.
os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
OmegaConf.register_new_resolver("gfpas.project_root", project_root, replace=True)
OmegaConf.register_new_resolver("gfpas.checkout_root", checkout_root, replace=True)
schema.register()


def share_cores_with_sibling_jobs() -> None:
    """In a sweep whose launcher runs n_jobs jobs side by side, give each job its share of the
    cores: torch threads outnumbering the cores spin in OpenMP barriers, and a 2-core machine
    ran convolutions 10-100x slower that way (measured here)."""
    if not HydraConfig.initialized():
        return
    hydra_cfg = HydraConfig.get()
    n_jobs = hydra_cfg.launcher.get("n_jobs") if hydra_cfg.mode == RunMode.MULTIRUN else None
    if n_jobs and n_jobs > 1:
        # Here, not at the top: torch takes seconds to import, and the app's other paths
        # (`--help`, task=describe) never touch it.
        import torch

        torch.set_num_threads(max(1, (os.cpu_count() or 1) // n_jobs))


def _finished_run_of(cfg: DictConfig) -> str | None:
    # MLflow (half a second to import) only for a run that asks to reuse one.
    from gfpas.tracking.run import finished_run_of

    return finished_run_of(cfg)


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
def main(cfg: DictConfig) -> Any:
    schema.validate(cfg)
    configure_output(cfg.verbose)
    if cfg.reuse_finished and (done := _finished_run_of(cfg)) is not None:
        log.info("task=%s: reused run %s, which finished with this config", cfg.task.name, done)
        return {"run_id": done, "reused": True}
    share_cores_with_sibling_jobs()
    return run_task(cfg)
