"""Hydra callback that gives every multirun a parent MLflow run with its jobs as children.

Job callbacks run inside the launcher's workers, so the parent's id travels explicitly, in a
file in the sweep directory that each job reads (:func:`gfpas.tracking.run.sweep_parent_run_id`).
When a job fails, Hydra's basic sweeper re-raises after the batch and `on_multirun_end` never
runs, so `on_job_end` marks the parent FAILED itself.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from hydra.core.utils import JobReturn, JobStatus
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig

from gfpas.tracking.store import ensure_experiment

# Hydra builds this callback on every start (`python -m gfpas task=describe` too), and MLflow,
# which gfpas.tracking.run imports, takes over a second to import: the hooks import it when a
# multirun needs it.


def _parent_file(config: DictConfig) -> Path:
    from gfpas.tracking.run import PARENT_RUN_FILE

    return Path(config.hydra.sweep.dir) / PARENT_RUN_FILE


def _read_parent(config: DictConfig) -> dict[str, str] | None:
    path = _parent_file(config)
    return json.loads(path.read_text()) if path.exists() else None


class MlflowSweepCallback(Callback):
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        if not config.tracking.enabled:
            return
        from mlflow.tracking import MlflowClient

        from gfpas.tracking.run import tracking_uri

        uri = tracking_uri(config)
        client = MlflowClient(uri)
        experiment_id = ensure_experiment(
            client,
            config.tracking.experiment,
            config.tracking.artifact_root,
            config.task.name,
            config.tracking.description,
        )
        sweep_dir = Path(config.hydra.sweep.dir)
        overrides = " ".join(config.hydra.overrides.task)
        run = client.create_run(
            experiment_id,
            run_name=f"sweep {sweep_dir.parent.name}/{sweep_dir.name}",
            tags={
                "gfpas.role": "sweep",
                "gfpas.task": str(config.task.name),
                "gfpas.preset": str(config.preset.name),
                "gfpas.overrides": overrides,
                "gfpas.sweep_dir": str(sweep_dir),
            },
        )
        sweep_dir.mkdir(parents=True, exist_ok=True)
        _parent_file(config).write_text(
            json.dumps({"run_id": run.info.run_id, "tracking_uri": uri})
        )

    def on_job_end(self, config: DictConfig, job_return: JobReturn, **kwargs: Any) -> None:
        if config.hydra.mode != RunMode.MULTIRUN:
            return  # a single run has no parent run
        parent = _read_parent(config)
        if parent is not None and job_return.status == JobStatus.FAILED:
            from mlflow.tracking import MlflowClient

            MlflowClient(parent["tracking_uri"]).set_terminated(parent["run_id"], "FAILED")

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        parent = _read_parent(config)
        if parent is None:
            return
        from mlflow.entities import RunStatus
        from mlflow.tracking import MlflowClient

        client = MlflowClient(parent["tracking_uri"])
        run = client.get_run(parent["run_id"])
        if run.info.status != RunStatus.to_string(RunStatus.RUNNING):
            return
        children = client.search_runs(
            [run.info.experiment_id], f"tags.mlflow.parentRunId = '{parent['run_id']}'"
        )
        failed = any(child.info.status != "FINISHED" for child in children)
        client.set_terminated(parent["run_id"], "FAILED" if failed else "FINISHED")
