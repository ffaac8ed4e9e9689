"""Paper Fig. 3b for a noise-ablation sweep: reward vs controller iteration of every job,
written to the sweep directory and logged to the sweep's parent run."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from mlflow.tracking import MlflowClient
from omegaconf import DictConfig

from gfpas.report.figures import noise_ablation_figure
from gfpas.report.runs import tag
from gfpas.tracking import tags as tag_names
from gfpas.tracking.run import PARENT_RUN_FILE


class NoiseAblationFigure(Callback):
    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        parent_file = Path(config.hydra.sweep.dir) / PARENT_RUN_FILE
        if not parent_file.exists():
            return
        parent = json.loads(parent_file.read_text())
        client = MlflowClient(parent["tracking_uri"])
        experiment = client.get_run(parent["run_id"]).info.experiment_id
        children = client.search_runs(
            [experiment], f"tags.mlflow.parentRunId = '{parent['run_id']}'"
        )
        runs = {
            (tag(r, tag_names.NOISE), tag(r, tag_names.ESTIMATOR), tag(r, tag_names.NOISE_SCALE)): r
            for r in children
        }
        path = noise_ablation_figure(
            runs, parent_file.parent / "noise_ablation.png", client,
            f"noise ablation (preset {config.preset.name})",
        )  # fmt: skip
        client.log_artifact(parent["run_id"], str(path), "figures")
