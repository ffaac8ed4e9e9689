"""What `python -m gfpas task=<name>` runs: `run(cfg)` of module gfpas.tasks.<name>."""

from __future__ import annotations

import importlib
from typing import Any

from omegaconf import DictConfig

from gfpas.tasks.configs import TASK_CONFIGS


def run_task(cfg: DictConfig) -> Any:
    name = cfg.task.name
    if name not in TASK_CONFIGS:
        raise ValueError(f"task.name={name!r} is not allowed: choose one of {sorted(TASK_CONFIGS)}")
    # Imported by name, when the task runs: the task modules pull in torch, Lightning, MLflow
    # and highway-env, which cost seconds and which `--help` or another task may not need.
    return importlib.import_module(f"gfpas.tasks.{name}").run(cfg)
