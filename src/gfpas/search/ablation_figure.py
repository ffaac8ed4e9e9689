"""Paper Fig. 3b for a noise-ablation sweep: reward vs controller iteration of every job,
written to the sweep directory and logged to the sweep's parent run."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from mlflow.tracking import MlflowClient
from omegaconf import DictConfig

from gfpas.report.plots import line_plot, metric_series
from gfpas.tracking.run import PARENT_RUN_FILE


def ablation_figure(client: MlflowClient, parent_run_id: str, path: Path) -> Path:
    parent = client.get_run(parent_run_id)
    children = client.search_runs(
        [parent.info.experiment_id], f"tags.mlflow.parentRunId = '{parent_run_id}'"
    )
    current, best = {}, {}
    for run in sorted(children, key=lambda r: r.data.tags.get("gfpas.sweep_job", "")):
        tags = run.data.tags
        label = f"{tags['gfpas.noise']} {tags['gfpas.estimator']} scale {tags['gfpas.noise_scale']}"
        current[label] = metric_series(client, run.info.run_id, "search/reward")
        best[label] = metric_series(client, run.info.run_id, "search/best_reward")
    return line_plot(
        [("reward of the controller's child", current), ("best reward so far", best)],
        "controller iteration",
        path,
        title=f"noise ablation (preset {parent.data.tags.get('gfpas.preset', '?')})",
    )


class NoiseAblationFigure(Callback):
    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        parent_file = Path(config.hydra.sweep.dir) / PARENT_RUN_FILE
        if not parent_file.exists():
            return
        parent = json.loads(parent_file.read_text())
        client = MlflowClient(parent["tracking_uri"])
        path = ablation_figure(client, parent["run_id"], parent_file.parent / "noise_ablation.png")
        client.log_artifact(parent["run_id"], str(path), "figures")
