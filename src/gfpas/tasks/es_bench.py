"""task=es_bench: the gradient-free engine on standard objectives, tracked in MLflow."""

from __future__ import annotations

import logging
from enum import Enum
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from gfpas.es import Checkpointer, GradientFreeOptimizer, make_backend, objectives, optimize
from gfpas.tasks.step_metrics import es_step_metrics
from gfpas.tracking import tags as tag_names
from gfpas.tracking.metrics import log_metrics
from gfpas.tracking.params import config_hash
from gfpas.tracking.run import tracked_run

log = logging.getLogger(__name__)


def state_dir(cfg: DictConfig) -> Path:
    return Path(cfg.paths.state_dir) / cfg.task.name / config_hash(cfg)


def run(cfg: DictConfig) -> dict[str, Any]:
    optimizer_cfg = OmegaConf.to_object(cfg.optimizer)
    task = cfg.task
    name = str(task.objective.value if isinstance(task.objective, Enum) else task.objective)
    objective = objectives.get(name)
    center_value = objectives.get(name, noise_free=True)
    theta0 = objectives.start_point(name, task.dim)
    checkpointer = Checkpointer(state_dir(cfg), every=task.checkpoint_every)
    optimizer = GradientFreeOptimizer(optimizer_cfg)
    tags = {
        tag_names.OBJECTIVE: name,
        tag_names.NOISE: optimizer_cfg.noise.value,
        tag_names.ESTIMATOR: optimizer_cfg.estimator.value,
        tag_names.STEP: optimizer_cfg.step.value,
    }
    run_name = f"{name}-{task.dim}-{optimizer_cfg.noise.value}-{optimizer_cfg.estimator.value}"
    with (
        tracked_run(cfg, run_name, tags, state_dir=checkpointer.directory) as run_id,
        make_backend(
            cfg.evaluation.backend.value, cfg.evaluation.workers, cfg.evaluation.ray_address
        ) as backend,
    ):
        # Only under the run's lock on the state directory: a run of this config may be live.
        if not cfg.resume:
            checkpointer.path.unlink(missing_ok=True)

        def on_step(state, info) -> None:
            metrics = es_step_metrics(state, info)
            metrics["es_bench/center_value"] = center_value(state.theta, 0)
            log_metrics(metrics, step=info.iteration)

        final = optimize(
            optimizer,
            objective,
            theta0,
            task.iterations,
            cfg.seed,
            backend,
            checkpointer=checkpointer,
            on_step=on_step,
            progress_every_s=cfg.progress_every_s,
        )
        summary = {
            "es_bench/initial_value": center_value(theta0, 0),
            "es_bench/final_value": center_value(final.theta, 0),
            "es_bench/iterations_per_s": final.iteration / max(final.wall_time_s, 1e-9),
        }
        log_metrics(summary)
    log.info(
        "%s: %s from %.6g to %.6g in %d iterations (run %s)",
        run_name,
        name,
        summary["es_bench/initial_value"],
        summary["es_bench/final_value"],
        final.iteration,
        run_id,
    )
    return {"run_id": run_id, **summary}
