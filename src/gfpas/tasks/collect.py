"""task=collect: the demonstrations stage (gfpas.demonstrations) run as a task, tracked in
MLflow, with a grid of sample frames (each condition over the same scenes) as an artifact."""

from __future__ import annotations

from typing import Any

import cv2
import mlflow
import numpy as np
from omegaconf import DictConfig

from gfpas.demonstrations import build_dataset, dataset_dir, domain_of
from gfpas.driving.camera import draw_speed_gauge
from gfpas.driving.conditions import CONDITIONS, apply_condition, condition_grid
from gfpas.driving.dataset import MANIFEST, episode_seed
from gfpas.driving.env import DriveEnv, as_domain
from gfpas.tracking import tags as tag_names
from gfpas.tracking.metrics import log_metrics
from gfpas.tracking.run import tracked_run


def sample_grid(task: DictConfig, seed: int, samples: int) -> np.ndarray:
    """Each condition (rows) over the same few scenes (columns) from both domains' roads."""
    env = DriveEnv(as_domain(domain_of(task, "source")))
    scenes = []
    for k in range(samples):
        env.reset(seed=episode_seed(seed, "train", 10_000 + k))
        for _ in range(10):
            env.step(env.expert_action())
        scenes.append((env.render_clean(), float(env.ego.speed)))
    rng = np.random.default_rng(seed)
    frames = {
        name: [
            draw_speed_gauge(apply_condition(name, s, rng, env.camera.spec), v, env.camera.spec)
            for s, v in scenes
        ]
        for name in CONDITIONS
    }
    return condition_grid(frames)


def run(cfg: DictConfig) -> dict[str, Any]:
    task = cfg.task
    root = dataset_dir(task, cfg.seed, cfg.paths.data_dir)
    # The dataset directory is the collection's resumable state: a rerun after a kill takes
    # over (and marks KILLED) the run that wrote its shards, and no two collections share it.
    with tracked_run(
        cfg, run_name=f"collect-{root.name}", tags={tag_names.DATASET: root.name}, state_dir=root
    ):
        summary = build_dataset(task, cfg.seed, cfg.paths.data_dir, cfg.progress_every_s)
        grid = sample_grid(task, cfg.seed, task.grid_samples)
        grid_path = root / "sample_frames.png"
        cv2.imwrite(str(grid_path), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))
        log_metrics(summary["metrics"])
        if mlflow.active_run() is not None:
            mlflow.log_artifact(str(grid_path))
            mlflow.log_artifact(str(root / MANIFEST))
    return {"dataset": str(root), "grid": str(grid_path), **summary["metrics"]}
