"""Hydra callback that gives every multirun a parent MLflow run with its jobs as children.

Job callbacks run inside the launcher's workers, so the parent's id travels explicitly, in a
file in the sweep directory that each job reads (:func:`gfpas.tracking.run.sweep_parent_run_id`).
When a job fails, Hydra's basic sweeper re-raises after the batch and `on_multirun_end` never
runs, so `on_job_end` marks the parent FAILED itself. A sweep process killed outright leaves
its parent RUNNING; the next run of the same sweep marks it KILLED (`on_multirun_start`).
"""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hydra.core.utils import JobReturn, JobStatus
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig

from gfpas.tracking import tags as tag_names
from gfpas.tracking.store import open_experiment

if TYPE_CHECKING:
    from mlflow.tracking import MlflowClient

# Hydra builds this callback on every start (`python -m gfpas task=describe` too), and MLflow,
# which gfpas.tracking.run imports, takes over a second to import: the hooks import it when a
# multirun needs it.


def _parent_file(config: DictConfig) -> Path:
    from gfpas.tracking.run import PARENT_RUN_FILE

    return Path(config.hydra.sweep.dir) / PARENT_RUN_FILE


def _read_parent(config: DictConfig) -> dict[str, str] | None:
    path = _parent_file(config)
    return json.loads(path.read_text()) if path.exists() else None


def _process_is_gone(tags: dict[str, str]) -> bool:
    """Whether the sweep process a parent run's tags name has ended: only provable on the host
    it ran on, and for a run that names its process (older ones do not)."""
    if tags.get(tag_names.HOST) != socket.gethostname() or tag_names.PID not in tags:
        return False
    try:
        os.kill(int(tags[tag_names.PID]), 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        pass  # alive: another user's process, which took the pid
    return False


def close_stale_parents(client: MlflowClient, experiment_id: str, tags: dict[str, str]) -> None:
    """Mark KILLED the RUNNING parents (and their RUNNING jobs) of earlier runs of this sweep
    (same task, preset and overrides) whose process is gone: a sweep killed outright."""
    query = f"attributes.status = 'RUNNING' and tags.`{tag_names.ROLE}` = 'sweep'"
    for parent in client.search_runs([experiment_id], query):
        # Compared here, not in the filter string: overrides may hold quotes.
        same_sweep = all(parent.data.tags.get(key) == value for key, value in tags.items())
        if not (same_sweep and _process_is_gone(parent.data.tags)):
            continue
        jobs = client.search_runs(
            [experiment_id],
            f"tags.mlflow.parentRunId = '{parent.info.run_id}' and attributes.status = 'RUNNING'",
        )
        for run in [*jobs, parent]:
            client.set_terminated(run.info.run_id, "KILLED")


class MlflowSweepCallback(Callback):
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        if not config.tracking.enabled:
            return

        from gfpas.tracking.run import tracking_uri

        uri = tracking_uri(config)
        client, experiment_id = open_experiment(uri, config.tracking, config.task.name)
        sweep_dir = Path(config.hydra.sweep.dir)
        tags = {
            tag_names.ROLE: "sweep",
            tag_names.TASK: str(config.task.name),
            tag_names.PRESET: str(config.preset.name),
            tag_names.OVERRIDES: " ".join(config.hydra.overrides.task),
        }
        close_stale_parents(client, experiment_id, tags)
        run = client.create_run(
            experiment_id,
            run_name=f"sweep {sweep_dir.parent.name}/{sweep_dir.name}",
            tags={
                **tags,
                tag_names.SWEEP_DIR: str(sweep_dir),
                # Who runs the sweep, so that a later run of it can tell this one was killed.
                tag_names.HOST: socket.gethostname(),
                tag_names.PID: str(os.getpid()),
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
