"""Many writers, one store: the PostgreSQL-backed tracking server and a fresh sqlite store.

Every process writes runs and metrics at once; afterwards no run and no metric is missing.
Artifacts logged through the server are read back by another process. Talks to 127.0.0.1
only.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import shutil
import signal
import socket
import tempfile
import threading
import time
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from gfpas.tracking import server as tracking_server
from gfpas.tracking.store import open_experiment

WRITERS = 6
RUNS_PER_WRITER = 4
METRICS_PER_RUN = 50  # 6 x 4 x (1 run + 50 metric writes) = 1,224 writes


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


try:
    tracking_server.pg_bin()
    HAVE_POSTGRES = True
except FileNotFoundError:
    HAVE_POSTGRES = False


@pytest.fixture(scope="module")
def running():
    if not HAVE_POSTGRES:
        pytest.skip("PostgreSQL's server binaries are not installed")
    # PostgreSQL runs as the postgres user when the tests run as root: its data directory
    # must be reachable by it, which pytest's per-user (0700) temporary root is not.
    root = Path(tempfile.mkdtemp(prefix="gfpas-tracking-"))
    root.chmod(0o755)
    instance = tracking_server.TrackingServer(root, port=free_port(), pg_port=free_port())
    instance.start_database()
    process = instance.start_mlflow()
    try:
        instance.wait_until_up(process)
        yield instance, process
    finally:
        tracking_server.stop(process)
        instance.stop_database()
        shutil.rmtree(root, ignore_errors=True)


@pytest.fixture
def server(running):
    return running[0]


def write_runs(uri: str, experiment: str, writer: int) -> list[str]:
    """One writer: open the experiment as gfpas does, then runs with metric histories."""
    tracking = OmegaConf.create(
        {"experiment": experiment, "artifact_root": "unused-under-a-server", "description": ""}
    )
    client, experiment_id = open_experiment(uri, tracking, "es_bench")
    run_ids = []
    for number in range(RUNS_PER_WRITER):
        run = client.create_run(experiment_id, run_name=f"writer{writer}-run{number}")
        for step in range(METRICS_PER_RUN):
            client.log_metric(run.info.run_id, "value", float(writer * 1000 + step), step=step)
        client.set_terminated(run.info.run_id)
        run_ids.append(run.info.run_id)
    return run_ids


def write_all_at_once(uri: str, experiment: str) -> list[str]:
    context = multiprocessing.get_context("spawn")
    with context.Pool(WRITERS) as pool:
        per_writer = pool.starmap(write_runs, [(uri, experiment, w) for w in range(WRITERS)])
    return [run_id for run_ids in per_writer for run_id in run_ids]


def assert_nothing_lost(uri: str, experiment: str, run_ids: list[str]) -> None:
    from mlflow.tracking import MlflowClient

    client = MlflowClient(uri)
    found = client.search_runs([client.get_experiment_by_name(experiment).experiment_id])
    assert len(run_ids) == WRITERS * RUNS_PER_WRITER
    assert sorted(run.info.run_id for run in found) == sorted(run_ids)
    for run_id in run_ids:
        history = client.get_metric_history(run_id, "value")
        assert sorted(point.step for point in history) == list(range(METRICS_PER_RUN))
        assert client.get_run(run_id).info.status == "FINISHED"


def test_six_writers_lose_nothing_on_the_server(server):
    run_ids = write_all_at_once(server.uri, "many_writers")
    assert_nothing_lost(server.uri, "many_writers", run_ids)


def test_six_writers_lose_nothing_on_a_fresh_sqlite_store(tmp_path):
    # All six open a store that does not exist yet: MLflow's schema migration must run once.
    uri = f"sqlite:///{tmp_path / 'fresh.db'}"
    run_ids = write_all_at_once(uri, "many_writers")
    assert_nothing_lost(uri, "many_writers", run_ids)


def log_artifact_through(uri: str, directory: str) -> str:
    import mlflow

    mlflow.set_tracking_uri(uri)
    tracking = OmegaConf.create(
        {"experiment": "artifacts", "artifact_root": directory, "description": ""}
    )
    _, experiment_id = open_experiment(uri, tracking, "es_bench")
    source = Path(directory) / "note.txt"
    source.write_text("logged by one process, read by another")
    with mlflow.start_run(experiment_id=experiment_id) as run:
        mlflow.log_artifact(str(source), artifact_path="notes")
        return run.info.run_id


def read_artifact_through(uri: str, run_id: str, directory: str) -> str:
    import mlflow

    mlflow.set_tracking_uri(uri)
    path = mlflow.artifacts.download_artifacts(
        run_id=run_id, artifact_path="notes/note.txt", dst_path=directory
    )
    return Path(path).read_text()


def test_artifacts_go_through_the_server_and_another_process_reads_them(server, tmp_path):
    context = multiprocessing.get_context("spawn")
    writer_dir, reader_dir = tmp_path / "writer", tmp_path / "reader"
    writer_dir.mkdir()
    reader_dir.mkdir()
    with context.Pool(1) as pool:
        run_id = pool.apply(log_artifact_through, (server.uri, str(writer_dir)))
    with context.Pool(1) as pool:
        text = pool.apply(read_artifact_through, (server.uri, run_id, str(reader_dir)))
    assert text == "logged by one process, read by another"
    # Stored by the server, under its artifacts destination, not at the writer's local path.
    from mlflow.tracking import MlflowClient

    assert (
        MlflowClient(server.uri).get_run(run_id).info.artifact_uri.startswith("mlflow-artifacts:")
    )
    stored = list((server.root / "artifacts").rglob("note.txt"))
    assert len(stored) == 1
    assert not any(writer_dir.rglob("notes"))


def test_the_server_refuses_to_start_without_postgres(monkeypatch):
    monkeypatch.setattr(tracking_server, "DEFAULT_PG_BIN", Path("/nonexistent"))
    monkeypatch.setattr(tracking_server.shutil, "which", lambda name: None)
    with pytest.raises(FileNotFoundError, match="initdb, pg_ctl"):
        tracking_server.pg_bin()


class RacingClient:
    """A client whose first tag write loses the insert race to another job's same tag."""

    def __init__(self):
        self.tags: dict[str, str] = {}
        self.writes = 0

    def set_experiment_tag(self, experiment_id, key, value):
        self.writes += 1
        if self.writes == 1:
            self.tags[key] = "the other job's value"
            raise RuntimeError('duplicate key value violates unique constraint "experiment_tag_pk"')
        self.tags[key] = value

    def get_experiment(self, experiment_id):
        return type("Experiment", (), {"tags": self.tags})()


def test_a_tag_write_losing_the_insert_race_sets_the_tag_again():
    from gfpas.tracking.store import _set_experiment_tag

    client = RacingClient()
    _set_experiment_tag(client, "1", "mlflow.note.content", "mine")
    assert client.tags == {"mlflow.note.content": "mine"}


def test_a_tag_write_failing_for_another_reason_is_not_hidden():
    from gfpas.tracking.store import _set_experiment_tag

    class Refusing(RacingClient):
        def set_experiment_tag(self, experiment_id, key, value):
            raise RuntimeError("permission denied")

    with pytest.raises(RuntimeError, match="permission denied"):
        _set_experiment_tag(Refusing(), "1", "mlflow.note.content", "mine")


def children(pid: int) -> list[int]:
    return [int(child) for child in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]


def cmdline(pid: int) -> bytes:
    return Path(f"/proc/{pid}/cmdline").read_bytes()


def uvicorn_workers(mlflow_process) -> list[int]:
    """The worker processes under `mlflow server`'s uvicorn supervisor (spawned, so beside
    them runs multiprocessing's resource tracker, which is no worker)."""
    (supervisor,) = [c for c in children(mlflow_process.pid) if b"uvicorn" in cmdline(c)]
    return sorted(c for c in children(supervisor) if b"--multiprocessing-fork" in cmdline(c))


# Longer than uvicorn's default worker healthcheck (5 s), after which its supervisor kills a
# worker that has not answered, and with it the connections that worker holds.
STALL_S = 8.0


def test_a_write_waiting_on_a_stalled_worker_is_answered_not_reset(running):
    # One way CI's reset create-run can come about under load: a worker that cannot answer
    # the supervisor's healthcheck in time is killed, and the run a writer was creating on
    # its connection is reset. MLflow's client does not resend a create-run (it could create
    # the run twice).
    from mlflow.tracking import MlflowClient

    instance, process = running
    client = MlflowClient(instance.uri)
    experiment_id = client.create_experiment("stalled_worker")  # a keep-alive connection
    workers = uvicorn_workers(process)
    assert len(workers) == instance.workers
    outcome: dict[str, object] = {}

    def create_run() -> None:
        try:
            outcome["run_id"] = client.create_run(experiment_id).info.run_id
        except Exception as error:  # reported by the assertion below
            outcome["error"] = error

    for pid in workers:
        os.kill(pid, signal.SIGSTOP)
    writer = threading.Thread(target=create_run)
    try:
        writer.start()
        time.sleep(STALL_S)
    finally:
        for pid in workers:
            # A worker the supervisor killed is gone: the assertions below say so.
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGCONT)
    writer.join(timeout=60)
    assert not writer.is_alive(), "the create-run got no answer within 60 s of the stall"
    assert "error" not in outcome, outcome.get("error")
    assert client.get_run(outcome["run_id"]).info.experiment_id == experiment_id
    assert uvicorn_workers(process) == workers  # none was killed and replaced


IDLE_S = 8.0  # longer than uvicorn's default keep-alive timeout (5 s)


def test_a_connection_idle_past_uvicorns_default_keep_alive_stays_open(server):
    # A server closing an idle connection resets a request the client sends on it just then;
    # MLflow's client resends most writes, but not a create-run.
    import http.client

    connection = http.client.HTTPConnection("127.0.0.1", server.port, timeout=30)
    try:
        connection.request("GET", "/health")
        assert connection.getresponse().read() == b"OK"
        local_port = connection.sock.getsockname()[1]
        time.sleep(IDLE_S)
        connection.request("GET", "/health")
        assert connection.getresponse().read() == b"OK"
        assert connection.sock.getsockname()[1] == local_port  # the same connection, reused
    finally:
        connection.close()
