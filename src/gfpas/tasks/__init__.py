"""What `python -m gfpas task=<name>` runs."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from omegaconf import DictConfig

from gfpas.tasks import (
    adapt,
    bc,
    collect,
    describe,
    es_bench,
    evaluate,
    expert_eval,
    report,
    search,
)

TASKS: dict[str, Callable[[DictConfig], Any]] = {
    "es_bench": es_bench.run,
    "collect": collect.run,
    "expert_eval": expert_eval.run,
    "describe": describe.run,
    "bc": bc.run,
    "search": search.run,
    "adapt": adapt.run,
    "evaluate": evaluate.run,
    "report": report.run,
}


def run_task(cfg: DictConfig) -> Any:
    name = cfg.task.name
    if name not in TASKS:
        raise ValueError(f"task.name={name!r} is not allowed: choose one of {sorted(TASKS)}")
    return TASKS[name](cfg)
