"""The lifecycle of one tracked MLflow run: config, commit and tags in; FAILED on any error,
KILLED on Ctrl-C or SIGTERM; one process at a time in a run's state directory."""

from __future__ import annotations

import fcntl
import json
import os
from collections.abc import Iterator, Mapping
from contextlib import contextmanager, nullcontext
from pathlib import Path

import mlflow
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient
from omegaconf import DictConfig, OmegaConf

from gfpas.termination import Terminated
from gfpas.tracking import tags as tag_names
from gfpas.tracking.git import git_commit
from gfpas.tracking.params import config_hash, flatten, resolved_container
from gfpas.tracking.store import absolute_tracking_uri, ensure_store, open_experiment

PARENT_RUN_FILE = "mlflow_parent_run.json"
# Beside a run's checkpoints: the MLflow run that last wrote them.
RUN_FILE = "mlflow_run.json"
# Beside them too: locked by the process running there, and holding its pid.
RUN_LOCK = ".run.lock"


class StateDirBusy(RuntimeError):
    """Another live process is running in the state directory a run asked for."""


def tracking_uri(cfg: DictConfig) -> str:
    return absolute_tracking_uri(cfg.tracking.uri, cfg.paths.root_dir)


def sweep_parent_run_id() -> str | None:
    """The parent run of this Hydra multirun job, written by the sweep callback; else None."""
    if not HydraConfig.initialized():
        return None
    hydra_cfg = HydraConfig.get()
    if hydra_cfg.mode != RunMode.MULTIRUN:
        return None
    parent_file = Path(hydra_cfg.sweep.dir) / PARENT_RUN_FILE
    if not parent_file.exists():
        return None
    return json.loads(parent_file.read_text())["run_id"]


def _hydra_tags() -> dict[str, str]:
    if not HydraConfig.initialized():
        return {}
    hydra_cfg = HydraConfig.get()
    tags = {tag_names.OVERRIDES: " ".join(hydra_cfg.overrides.task)}
    if hydra_cfg.mode == RunMode.MULTIRUN:
        tags[tag_names.SWEEP_JOB] = str(hydra_cfg.job.num)
    return tags


def _take_over_from(client: MlflowClient, state_dir: Path) -> dict[str, str]:
    """Tags linking a resumed run to the run that wrote `state_dir` before.

    A process killed outright (SIGKILL, power loss) leaves its run RUNNING; the run that
    resumes from its checkpoints marks it KILLED, so nothing stays RUNNING.
    """
    record = state_dir / RUN_FILE
    if not record.exists():
        return {}
    previous = json.loads(record.read_text())["run_id"]
    try:
        if client.get_run(previous).info.status == "RUNNING":
            client.set_terminated(previous, "KILLED")
    except MlflowException:
        return {}  # that run lives in another store
    return {tag_names.RESUMED_FROM_RUN: previous}


@contextmanager
def _exclusive(state_dir: Path) -> Iterator[None]:
    """Hold `state_dir`'s run lock for the block; refuse at once if a live process holds it.

    Two runs of one config share its state directory: the second would "resume" from the
    first's live checkpoint, write over it, and mark the live run KILLED. The lock is an
    flock, so it dies with its process: a killed run leaves nothing to clean up.
    """
    state_dir.mkdir(parents=True, exist_ok=True)
    # "a+", not "w": opening must not erase the pid of the holder this may have to name.
    with open(state_dir / RUN_LOCK, "a+") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "unknown"
            raise StateDirBusy(
                f"state directory {state_dir} is in use: another process (pid {holder}) is "
                "running this config; wait for it to end or stop it, or change the config"
            ) from None
        handle.truncate(0)
        handle.write(str(os.getpid()))
        handle.flush()
        yield


def finished_run_of(cfg: DictConfig) -> str | None:
    """The id of a FINISHED run of this task with this config hash, in any experiment."""
    if not cfg.tracking.enabled:
        return None
    uri = tracking_uri(cfg)
    ensure_store(uri)
    client = MlflowClient(uri)
    experiments = [e.experiment_id for e in client.search_experiments()]
    if not experiments:
        return None
    runs = client.search_runs(
        experiments,
        f"tags.`{tag_names.CONFIG_HASH}` = '{config_hash(cfg)}' and "
        f"tags.`{tag_names.TASK}` = '{cfg.task.name}' and attributes.status = 'FINISHED'",
        max_results=1,
    )
    return runs[0].info.run_id if runs else None


@contextmanager
def tracked_run(
    cfg: DictConfig,
    run_name: str | None = None,
    tags: Mapping[str, str] | None = None,
    state_dir: Path | None = None,
) -> Iterator[str | None]:
    """Start a run in the project's store (nested under the sweep's parent in a multirun),
    log the resolved config as params and as `config.yaml`, and yield the run id.

    The run ends FINISHED, or FAILED if the body raises (a full disk too), or KILLED on
    Ctrl-C or SIGTERM (:mod:`gfpas.termination`). With `tracking.enabled=false` nothing is
    tracked and None is yielded. `state_dir` is where the run keeps resumable state: the run
    holds it alone (:class:`StateDirBusy` if another process does), and records its id there
    for the run that resumes it.
    """
    with _exclusive(state_dir) if state_dir is not None else nullcontext():
        if not cfg.tracking.enabled:
            yield None
            return
        uri = tracking_uri(cfg)
        client, experiment_id = open_experiment(uri, cfg.tracking, cfg.task.name)
        mlflow.set_tracking_uri(uri)
        resume_tags = _take_over_from(client, state_dir) if state_dir is not None else {}
        commit, dirty = git_commit()
        all_tags = {
            tag_names.TASK: str(cfg.task.name),
            tag_names.PRESET: str(cfg.preset.name),
            # The study a run belongs to (its experiment's name), for reports that look it up.
            tag_names.STUDY: str(cfg.tracking.experiment),
            tag_names.CONFIG_HASH: config_hash(cfg),
            "mlflow.source.git.commit": commit,
            tag_names.GIT_DIRTY: str(dirty).lower(),
            **_hydra_tags(),
            **resume_tags,
            **(tags or {}),
        }
        run = mlflow.start_run(
            experiment_id=experiment_id,
            run_name=run_name,
            parent_run_id=sweep_parent_run_id(),
            tags=all_tags,
        )
        # Everything after start_run inside the try: a write that fails here (a full disk)
        # must end the run FAILED, not leave it RUNNING.
        try:
            if state_dir is not None:
                (state_dir / RUN_FILE).write_text(json.dumps({"run_id": run.info.run_id}))
            mlflow.log_params(flatten(resolved_container(cfg)))
            mlflow.log_text(OmegaConf.to_yaml(cfg, resolve=True), "config.yaml")
            yield run.info.run_id
        except BaseException as error:
            killed = isinstance(error, KeyboardInterrupt | Terminated)
            mlflow.end_run(status="KILLED" if killed else "FAILED")
            raise
        mlflow.end_run(status="FINISHED")
