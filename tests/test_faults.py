"""Faults: a training killed and resumed is the uninterrupted training; concurrent writers
of one file never collide; damaged cache records and dataset shards are never trusted; every
run ends in a terminal state (signals, kills, a full disk); runs started together share a
fresh store but never a state directory; names from the config stay plain names."""

from __future__ import annotations

import errno
import json
import logging
import os
import re
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch
from mlflow.tracking import MlflowClient

from gfpas import checksums, trained
from gfpas.atomic import atomic_file, atomic_write_bytes
from gfpas.checksums import read_checked, write_checked
from gfpas.demonstrations import dataset_dir
from gfpas.driving import dataset
from gfpas.driving.conditions import CONDITIONS
from gfpas.driving.dataset import (
    MANIFEST,
    VERIFIED,
    CorruptShardError,
    DemoSplit,
    ShardWriter,
    shard_dir,
)
from gfpas.driving.domains import ROADS
from gfpas.es.checkpoint import Checkpointer
from gfpas.models.arch import ArchSpec, ConvLayer, FcLayer
from gfpas.models.data import channel_statistics
from gfpas.schema import CONF_DIR, validate
from gfpas.search.children import ChildRecord, ChildTrainer, ChildTrainingConfig
from gfpas.tasks import es_bench, run_task
from gfpas.tasks.adapt import initial_policy
from gfpas.tasks.evaluate import load_evaluated_policy
from gfpas.tracking.run import RUN_FILE, RUN_LOCK

# Dropout in the network: its masks, like the shuffling, must come out the same on resume.
BC = ["task=bc", "model=tiny", "model.fc.0.dropout_keep=0.5", "preset=smoke",
      "task.epochs=4", "task.batch_size=8", "task.eval_episodes=0"]  # fmt: skip
KILL_EPOCH = 2


def fake_demos(root: Path) -> Path:
    """A dataset at `root` made up rather than driven (a real collection takes ~10 s): random
    frames, labels a function of them, shards and the manifest's shard list as task=collect
    writes them; 48 train frames are 6 batches of 8 an epoch."""
    rng = np.random.default_rng(0)
    shards = []
    for split, count in {"train": 48, "val": 16, "test": 16}.items():
        writer = ShardWriter()
        for step in range(count):
            frame = rng.integers(0, 256, (66, 200, 3), dtype=np.uint8)
            left = frame[:, :100].mean() / 255
            label = [2 * left - 1, left, 1 - left]
            writer.add(frame, label, 0, step, ROADS[0], CONDITIONS[0], 0.0, 20.0)
        path = shard_dir(root, split, 0)
        record = writer.write(path, {"split": split, "episodes": [0]})
        relative = str(path.relative_to(root))
        checksums = record["checksums"]
        shards.append({"split": split, "path": relative, "frames": count, "checksums": checksums})
    (root / MANIFEST).write_text(json.dumps({"shards": shards}))
    return root


def epoch_history(checkpoint: Path) -> dict[str, list[float]]:
    return torch.load(checkpoint, weights_only=True)["callbacks"]["EpochMetrics"]


# Runs task=bc with a callback that SIGKILLs the process at the third batch of KILL_EPOCH,
# after the checkpoint of the epoch before was written.
KILLER = """
import os, signal, sys
from lightning.pytorch.callbacks import Callback
import gfpas.tasks.bc as bc

class Kill(Callback):
    def on_train_batch_start(self, trainer, pl_module, batch, batch_index):
        if trainer.current_epoch == {epoch} and batch_index == 2:
            os.kill(os.getpid(), signal.SIGKILL)

make_trainer = bc._trainer
def killing_trainer(*args):
    trainer = make_trainer(*args)
    trainer.callbacks.append(Kill())
    return trainer
bc._trainer = killing_trainer

from gfpas.app import main
sys.argv[1:] = {args!r}
main()
"""


def test_a_bc_training_killed_mid_epoch_resumes_to_the_uninterrupted_training(make_cfg, tmp_path):
    cfg = make_cfg(*BC)
    fake_demos(dataset_dir(cfg.task.data, cfg.seed, cfg.paths.data_dir))
    last = Path(run_task(cfg)["checkpoint"])
    uninterrupted = epoch_history(last)
    weights = torch.load(last, weights_only=True)["state_dict"]
    shutil.rmtree(last.parent)

    env = {**os.environ, "GFPAS_ROOT": str(tmp_path)}
    env.pop("MLFLOW_TRACKING_URI", None)
    script = KILLER.format(epoch=KILL_EPOCH, args=BC)
    killed = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env,
                            capture_output=True, text=True, timeout=120)  # fmt: skip
    assert killed.returncode == -9, killed.stderr
    assert torch.load(last, weights_only=True)["epoch"] == KILL_EPOCH - 1

    run_task(cfg)
    resumed = epoch_history(last)
    assert len(resumed["train_total"]) == cfg.task.epochs
    assert resumed == uninterrupted
    for name, tensor in torch.load(last, weights_only=True)["state_dict"].items():
        assert torch.equal(tensor, weights[name]), name


def test_concurrent_writers_of_one_file_never_collide(tmp_path):
    target = tmp_path / "record.json"
    payloads = [bytes([ord("a") + n]) * 50_000 for n in range(2)]
    errors: list[BaseException] = []

    def write(payload: bytes) -> None:
        try:
            for _ in range(300):
                atomic_write_bytes(target, payload)
        except BaseException as error:
            errors.append(error)

    writers = [threading.Thread(target=write, args=(payload,)) for payload in payloads]
    for writer in writers:
        writer.start()
    for writer in writers:
        writer.join()
    assert errors == []
    assert target.read_bytes() in payloads
    assert list(tmp_path.iterdir()) == [target]  # no temp file left behind
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask  # as open() would have made it


def test_a_failed_write_leaves_the_previous_file_and_no_temp_file(tmp_path):
    target = tmp_path / "es_state.npz"
    atomic_write_bytes(target, b"previous")
    with pytest.raises(RuntimeError, match="mid-write"), atomic_file(target) as fh:
        fh.write(b"half of the new")
        raise RuntimeError("failed mid-write")
    assert target.read_bytes() == b"previous"
    assert list(tmp_path.iterdir()) == [target]


SMALL_CHILD = ArchSpec(conv=[ConvLayer(5, 5, 3, 3, 4, 2, 1.0)], fc=[FcLayer(8, 1.0)])


def child_trainer(demos: Path, cache: Path) -> ChildTrainer:
    stats = channel_statistics(DemoSplit(demos, "train"))
    config = ChildTrainingConfig(epochs=1, train_frames=16, val_frames=8, batch_size=8)
    return ChildTrainer(demos, stats, config, cache, seed=0)


def test_two_searches_writing_one_child_record_never_collide(tmp_path):
    demos = fake_demos(tmp_path / "demos")
    searches = [child_trainer(demos, tmp_path / "cache") for _ in range(2)]
    key = searches[0].key(SMALL_CHILD)
    record = ChildRecord(key, SMALL_CHILD.canonical(), 1234, -0.5, [0.5], [0.6], seconds=1.0)
    errors: list[BaseException] = []

    def write(search: ChildTrainer) -> None:
        try:
            for _ in range(200):
                search.store(record)
        except BaseException as error:
            errors.append(error)

    writers = [threading.Thread(target=write, args=(search,)) for search in searches]
    for writer in writers:
        writer.start()
    for writer in writers:
        writer.join()
    assert errors == []
    assert searches[1].cached(SMALL_CHILD) == record
    assert [p.name for p in (tmp_path / "cache").iterdir()] == [f"{record.key}.json"]


@pytest.mark.parametrize("damage", ["truncated", "edited"])
def test_a_damaged_child_record_is_a_miss_and_is_rewritten(tmp_path, caplog, damage):
    children = child_trainer(fake_demos(tmp_path / "demos"), tmp_path / "cache")
    record, hit = children.train(SMALL_CHILD)
    path = tmp_path / "cache" / f"{record.key}.json"
    text = path.read_text()
    if damage == "truncated":  # a disk full, or a copy cut short
        path.write_text(text[: len(text) // 2])
    else:  # a perfect R1, by hand
        assert f'"r1": {record.r1!r}' in text
        path.write_text(text.replace(f'"r1": {record.r1!r}', '"r1": 0.0'))
    with caplog.at_level(logging.WARNING, logger="gfpas.search.children"):
        assert children.cached(SMALL_CHILD) is None
    assert f"child cache file {path} is not trusted" in caplog.text
    again, hit = children.train(SMALL_CHILD)
    assert not hit and (again.r1, again.val_total) == (record.r1, record.val_total)
    assert children.cached(SMALL_CHILD) == again  # the file was rewritten, whole


def flip_a_byte(path: Path) -> None:
    with open(path, "r+b") as fh:
        fh.seek(-100, os.SEEK_END)
        byte = fh.read(1)[0]
        fh.seek(-1, os.SEEK_CUR)
        fh.write(bytes([byte ^ 0xFF]))


def test_bc_refuses_a_damaged_shard_naming_it(make_cfg):
    cfg = make_cfg(*BC)
    root = fake_demos(dataset_dir(cfg.task.data, cfg.seed, cfg.paths.data_dir))
    frames = root / "train" / "shard-00000" / "frames.npy"
    flip_a_byte(frames)
    named = rf"shard file {re.escape(str(frames))} does not match"
    with pytest.raises(CorruptShardError, match=rf"{named} .* delete {re.escape(str(root))} "):
        run_task(cfg)


def test_a_verified_dataset_is_hashed_again_only_when_a_shard_changes(tmp_path, monkeypatch):
    root = fake_demos(tmp_path / "demos")
    DemoSplit(root, "train")
    assert (root / VERIFIED).exists()
    hashed: list[Path] = []
    real_sha256 = dataset.sha256
    monkeypatch.setattr(dataset, "sha256", lambda path: hashed.append(path) or real_sha256(path))
    DemoSplit(root, "val")
    assert hashed == []
    time.sleep(0.05)  # past the filesystem's timestamp granularity: the edit changes the mtime
    labels = root / "val" / "shard-00000" / "labels.npy"
    flip_a_byte(labels)
    with pytest.raises(CorruptShardError, match=re.escape(str(labels))):
        DemoSplit(root, "train")


# --- every run ends in a terminal state; one process per store creation and state dir ------

# A smoke ES bench that runs for minutes (about 160 iterations/s): long enough to be stopped.
LONG_BENCH = ["task=es_bench", "preset=smoke", "task.iterations=100000"]


def cli_env(root: Path) -> dict[str, str]:
    env = {**os.environ, "GFPAS_ROOT": str(root)}
    env.pop("MLFLOW_TRACKING_URI", None)
    return env


def start_cli(root: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "gfpas", *args],
        cwd=root,
        env=cli_env(root),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def started_run(root: Path, record: str, process: subprocess.Popen, timeout: float = 60) -> str:
    """The id of the run `process` started, once its state directory records it in `record`
    (a pattern under `root`): the run is RUNNING then."""
    deadline = time.time() + timeout
    while not (records := list(root.glob(record))):
        assert process.poll() is None, process.stderr.read()
        assert time.time() < deadline, "the run did not start"
        time.sleep(0.05)
    return json.loads(records[0].read_text())["run_id"]


BENCH_RUN_RECORD = f"state/es_bench/*/{RUN_FILE}"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signalled_run_ends_killed(tmp_path, store, sig):
    process = start_cli(tmp_path, *LONG_BENCH)
    run_id = started_run(tmp_path, BENCH_RUN_RECORD, process)
    assert store.get_run(run_id).info.status == "RUNNING"
    process.send_signal(sig)
    assert process.wait(timeout=30) != 0
    assert store.get_run(run_id).info.status == "KILLED", process.stderr.read()
    if sig == signal.SIGTERM:
        assert process.returncode == 128 + signal.SIGTERM


# SIGTERM to the pipeline alone (a scheduler, `kill`); SIGINT to its whole process group, as a
# terminal's Ctrl-C sends it, so the stage gets it twice: directly and passed on. The second
# runs in `make test-slow` (the two take 45 s of `make test`).
@pytest.mark.parametrize(
    ("sig", "to_group"),
    [(signal.SIGTERM, False), pytest.param(signal.SIGINT, True, marks=pytest.mark.slow)],
)
def test_a_signalled_pipeline_stops_its_stage_and_waits_for_it(tmp_path, store, sig, to_group):
    pipeline = subprocess.Popen(
        [sys.executable, "-m", "gfpas.pipeline", "--preset", "smoke"],
        cwd=tmp_path,
        env=cli_env(tmp_path),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    stage_pid = None
    try:
        # The first stage, the collection, holds its dataset directory while it runs.
        run_id = started_run(tmp_path, f"data/demos/*/{RUN_FILE}", pipeline)
        (lock,) = tmp_path.glob(f"data/demos/*/{RUN_LOCK}")
        stage_pid = int(lock.read_text())
        assert stage_pid != pipeline.pid
        if to_group:
            os.killpg(pipeline.pid, sig)
        else:
            pipeline.send_signal(sig)
        out, err = pipeline.communicate(timeout=60)
    finally:
        pipeline.kill()
        if stage_pid is not None and pipeline.returncode is None:
            os.kill(stage_pid, signal.SIGKILL)
    assert pipeline.returncode == 128 + sig, err
    assert store.get_run(run_id).info.status == "KILLED", err
    with pytest.raises(ProcessLookupError):
        os.kill(stage_pid, 0)  # the stage ended, and the pipeline reaped it
    name = signal.Signals(sig).name
    assert f"stage 1 (demonstrations (source train/val, target test)) stopped by {name}" in out
    timings = (tmp_path / "docs" / "report" / "smoke" / "timings.md").read_text()
    assert f"stopped by {name} (exit code {128 + sig})" in timings


def test_a_second_run_of_a_live_config_is_refused_at_once(tmp_path, store):
    first = start_cli(tmp_path, *LONG_BENCH)
    try:
        run_id = started_run(tmp_path, BENCH_RUN_RECORD, first)
        second = subprocess.run(
            [sys.executable, "-m", "gfpas", *LONG_BENCH],
            cwd=tmp_path,
            env=cli_env(tmp_path),
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert second.returncode != 0
        state_dir = next(tmp_path.glob("state/es_bench/*"))
        assert f"state directory {state_dir} is in use" in second.stderr
        assert f"another process (pid {first.pid}) is running this config" in second.stderr
        assert first.poll() is None
        assert store.get_run(run_id).info.status == "RUNNING"
        runs = store.search_runs([store.get_experiment_by_name("es_bench").experiment_id])
        assert [r.info.run_id for r in runs] == [run_id]  # the second started none
    finally:
        first.kill()
        first.wait()


def test_runs_started_together_on_a_fresh_root_all_succeed(tmp_path):
    # Each its own config (seed), so that only the store is shared; the store is made by them
    # (the `store` fixture would create it first).
    processes = [
        start_cli(tmp_path, "task=es_bench", "preset=smoke", f"seed={seed}") for seed in range(3)
    ]
    for process in processes:
        assert process.wait(timeout=120) == 0, process.stderr.read()
    store = MlflowClient(f"sqlite:///{tmp_path}/mlflow.db")
    runs = store.search_runs([store.get_experiment_by_name("es_bench").experiment_id])
    assert sorted(r.info.status for r in runs) == ["FINISHED"] * 3


def test_a_killed_collection_is_taken_over_by_its_rerun(tmp_path, make_cfg, store):
    args = ["task=collect", "preset=smoke", "task.grid_samples=1", "task.train_episodes=6",
            "task.episodes_per_shard=1", "task.workers=1"]  # fmt: skip
    root = dataset_dir(make_cfg(*args).task, 0, tmp_path / "data")
    process = start_cli(tmp_path, *args)
    killed = started_run(root, RUN_FILE, process)
    deadline = time.time() + 60
    while not list(root.glob("train/shard-*/shard.json")) and time.time() < deadline:
        time.sleep(0.05)
    process.kill()
    process.wait()
    assert store.get_run(killed).info.status == "RUNNING"  # what a kill -9 leaves
    subprocess.run([sys.executable, "-m", "gfpas", *args], cwd=tmp_path, env=cli_env(tmp_path),
                   check=True, capture_output=True, timeout=120)  # fmt: skip
    assert store.get_run(killed).info.status == "KILLED"
    rerun = json.loads((root / RUN_FILE).read_text())["run_id"]
    assert store.get_run(rerun).info.status == "FINISHED"
    assert store.get_run(rerun).data.tags["gfpas.resumed_from_run"] == killed


# Runs a sweep whose first job SIGKILLs the whole process once its run has started.
SWEEP_KILLER = """
import os, signal, sys
import gfpas.tasks.es_bench as es_bench

def killed(*args, **kwargs):
    os.kill(os.getpid(), signal.SIGKILL)

es_bench.optimize = killed
from gfpas.app import main
sys.argv[1:] = {args!r}
main()
"""


def test_a_rerun_sweep_closes_the_parent_its_killed_predecessor_left(tmp_path, store):
    args = ["task=es_bench", "preset=smoke", "seed=0,1", "-m"]
    script = SWEEP_KILLER.format(args=args)
    killed = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=cli_env(tmp_path),
                            capture_output=True, text=True, timeout=60)  # fmt: skip
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    experiment = store.get_experiment_by_name("es_bench").experiment_id
    (stale,) = store.search_runs([experiment], "tags.`gfpas.role` = 'sweep'")
    (stale_job,) = store.search_runs(
        [experiment], f"tags.mlflow.parentRunId = '{stale.info.run_id}'"
    )
    assert (stale.info.status, stale_job.info.status) == ("RUNNING", "RUNNING")
    assert stale.data.tags["gfpas.pid"] and stale.data.tags["gfpas.host"]

    subprocess.run([sys.executable, "-m", "gfpas", *args], cwd=tmp_path, env=cli_env(tmp_path),
                   check=True, capture_output=True, timeout=120)  # fmt: skip
    assert store.get_run(stale.info.run_id).info.status == "KILLED"
    assert store.get_run(stale_job.info.run_id).info.status == "KILLED"
    parents = store.search_runs([experiment], "tags.`gfpas.role` = 'sweep'")
    assert sorted(p.info.status for p in parents) == ["FINISHED", "KILLED"]


def no_space(path: object) -> OSError:
    return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))


@pytest.mark.parametrize("write", ["run record", "checkpoint"])
def test_a_full_disk_ends_the_run_failed(make_cfg, store, monkeypatch, write):
    cfg = make_cfg("task=es_bench", "preset=smoke")
    if write == "run record":  # the first write of a run, right after it started
        real_write_text = Path.write_text

        def write_text(self: Path, *args, **kwargs) -> int:
            if self.name == RUN_FILE:
                raise no_space(self)
            return real_write_text(self, *args, **kwargs)

        monkeypatch.setattr(Path, "write_text", write_text)
    else:  # the checkpoint at iteration 20; the one of iteration 10 stays

        def save(self: Checkpointer, state) -> None:
            if state.iteration == 20:
                raise no_space(self.path)
            real_save(self, state)

        real_save = Checkpointer.save
        monkeypatch.setattr(Checkpointer, "save", save)
    with pytest.raises(OSError) as raised:
        run_task(cfg)
    assert raised.value.errno == errno.ENOSPC
    (run,) = store.search_runs([store.get_experiment_by_name("es_bench").experiment_id])
    assert run.info.status == "FAILED"


# --- names from the config that become paths ------------------------------------------------

SEARCH = ["task=search", "preset=smoke", "search_space=tiny"]


@pytest.mark.parametrize(
    ("key", "value", "task"),
    [
        ("task.export_name", "../../conf/model/tiny", SEARCH),
        ("task.export_name", "a/b", SEARCH),
        ("task.export_name", ".hidden", SEARCH),
        ("tracking.experiment", "../elsewhere", ["task=es_bench"]),
        ("tracking.experiment", "two words", ["task=es_bench"]),
        ("task.name", "../es_bench", ["task=es_bench"]),
    ],
)
def test_a_name_that_becomes_a_path_must_be_plain(make_cfg, key, value, task):
    cfg = make_cfg(*task, f"{key}='{value}'")
    with pytest.raises(ValueError, match=rf"^{re.escape(key)}='{re.escape(value)}' .* plain name"):
        validate(cfg)


def test_an_export_never_takes_a_shipped_models_name(make_cfg, tmp_path):
    shipped = CONF_DIR / "model" / "tiny.yaml"
    shadowed = r"would shadow the shipped model=tiny .*loading the export instead"
    with pytest.raises(ValueError, match=shadowed):
        validate(make_cfg(*SEARCH, "task.export_name=tiny"))
    # With the project root at the checkout, the export would overwrite the shipped file.
    at_checkout = make_cfg(*SEARCH, "task.export_name=tiny")
    at_checkout.paths.root_dir = str(CONF_DIR.parent)
    overwritten = rf"shipped model=tiny \({re.escape(str(shipped))}\), overwriting it"
    with pytest.raises(ValueError, match=overwritten):
        validate(at_checkout)
    validate(make_cfg(*SEARCH, "task.export_name=found"))
    # The study's searches (run from the checkout, as make reproduce-tables runs them) export
    # under names the checkout does not ship; an earlier export of theirs there is rewritten.
    studies = [["+experiment=search_small", f"task.strategy={s}"] for s in ("es", "random")]
    for overrides in [*studies, ["+experiment=search_large"]]:
        study = make_cfg(*overrides)
        study.paths.root_dir = str(CONF_DIR.parent)
        validate(study)


def test_a_project_roots_export_is_loaded_before_the_checkouts_of_that_name(run_cli, tmp_path):
    # `make reproduce-tables` run in the checkout leaves its exports there (untracked); a study
    # under another project root exports its own under the same names and must load those.
    name = f"export_probe_{os.getpid()}"
    layer = {"filter_height": 3, "filter_width": 3, "stride_height": 1, "stride_width": 1,
             "max_pool": 1, "dropout_keep": 1.0}  # fmt: skip
    mine = ArchSpec.from_dict({"conv": [{**layer, "filters": 16}], "fc": [], "outputs": 3})
    theirs = ArchSpec.from_dict({"conv": [{**layer, "filters": 32}], "fc": [], "outputs": 3})
    at_checkout = CONF_DIR / "model" / f"{name}.yaml"
    (tmp_path / "conf" / "model").mkdir(parents=True)
    (tmp_path / "conf" / "model" / f"{name}.yaml").write_text(mine.to_model_yaml(name, "paper"))
    at_checkout.write_text(theirs.to_model_yaml(name, "paper"))
    try:
        lines = run_cli("task=describe", f"model={name}").stdout.splitlines()
    finally:
        at_checkout.unlink()
    assert f"model={name}  {mine.canonical()}" in lines, lines


# --- worker processes die with the process that started them ---------------------------------


def _children(pid: int) -> set[int]:
    """The processes whose parent is `pid`, from /proc (psutil is not a dependency)."""
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            # The fields after the command name (in parentheses, which may hold spaces).
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # it ended while the listing was read
            continue
        if int(fields[1]) == pid:
            found.add(int(stat.parent.name))
    return found


def _running(pid: int) -> bool:
    """Alive, and not a zombie left for init to reap."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


@pytest.mark.skipif(sys.platform != "linux", reason="lists processes from /proc")
def test_a_collection_killed_mid_shard_leaves_no_process_behind(tmp_path):
    env = {**os.environ, "GFPAS_ROOT": str(tmp_path)}
    env.pop("MLFLOW_TRACKING_URI", None)
    # Eight shards of one 30 s episode on two workers: seconds of work left after the first.
    args = ["task=collect", "preset=smoke", "task.train_episodes=8", "task.val_episodes=0",
            "task.test_episodes=0", "task.episodes_per_shard=1", "task.episode_s=30",
            "task.workers=2", "tracking.enabled=false"]  # fmt: skip
    with open(tmp_path / "stderr.txt", "w") as stderr:
        parent = subprocess.Popen([sys.executable, "-m", "gfpas", *args], cwd=tmp_path, env=env,
                                  stdout=subprocess.DEVNULL, stderr=stderr)  # fmt: skip
    children: dict[int, str] = {}  # pid → command line, read while the parent lives

    def look() -> None:
        for pid in _children(parent.pid):
            children[pid] = _cmdline(pid) or children.get(pid, "")

    try:
        deadline = time.monotonic() + 120
        # Once the first shard is written the workers are in the next ones.
        while not list(tmp_path.glob("data/demos/*/train/shard-*/shard.json")):
            assert parent.poll() is None, (tmp_path / "stderr.txt").read_text()
            assert time.monotonic() < deadline, "no shard written in 120 s"
            look()
            time.sleep(0.05)
        look()
        parent.kill()
        parent.wait()
        workers = [pid for pid, cmdline in children.items() if "spawn_main" in cmdline]
        assert len(workers) == 2, children
        deadline = time.monotonic() + 5
        while (left := {p for p in children if _running(p)}) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not left, {pid: children[pid] for pid in left}
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        for pid in children:
            if _running(pid) and "multiprocessing" in _cmdline(pid):
                os.kill(pid, signal.SIGKILL)


# --- checkpoints, manifests and the store are checked before they are used -------------------


def flip_bytes_in_entries(path: Path, chosen: Callable[[str], bool], count: int = 16) -> int:
    """Invert `count` bytes mid-way through each chosen entry of zip `path` (a torch checkpoint
    or an npz: entries stored, not compressed), leaving the archive readable; returns how many
    entries were damaged."""
    starts = []
    with zipfile.ZipFile(path) as archive, open(path, "rb") as fh:
        for info in archive.infolist():
            if chosen(info.filename) and info.file_size >= count:
                # The local header: 30 bytes, its name and extra field's lengths at 26.
                fh.seek(info.header_offset + 26)
                name, extra = struct.unpack("<HH", fh.read(4))
                data = info.header_offset + 30 + name + extra
                starts.append(data + (info.file_size - count) // 2)
    with open(path, "r+b") as fh:
        for start in starts:
            fh.seek(start)
            flipped = bytes(b ^ 0xFF for b in fh.read(count))
            fh.seek(start)
            fh.write(flipped)
    return len(starts)


def test_a_damaged_bc_checkpoint_is_refused_by_every_task_loading_it(make_cfg):
    cfg = make_cfg(*BC)
    fake_demos(dataset_dir(cfg.task.data, cfg.seed, cfg.paths.data_dir))
    last = Path(run_task(cfg)["checkpoint"])
    # Every tensor: the file still loads, with wrong weights (a test MSE of 1.9e12 once).
    assert flip_bytes_in_entries(last, lambda name: "/data/" in name) > 0
    refused = (
        rf"^checkpoint {re.escape(str(last))} does not match its checksum in "
        rf"{re.escape(str(last))}.sha256: .*; delete {re.escape(str(last.parent))} and"
    )
    with pytest.raises(RuntimeError, match=refused):
        run_task(cfg)  # bc resumes from last.ckpt (a finished training is tested again)
    # The same training nested in the tasks that start from it.
    nested = ["model=tiny", "model.fc.0.dropout_keep=0.5", "preset=smoke", "task.bc.epochs=4",
              "task.bc.batch_size=8", "task.bc.eval_episodes=0"]  # fmt: skip
    adapt_cfg, evaluate_cfg = make_cfg("task=adapt", *nested), make_cfg("task=evaluate", *nested)
    for later in (adapt_cfg, evaluate_cfg):
        assert trained.state_dir_of(trained.as_bc_config(later)) == last.parent
    with pytest.raises(RuntimeError, match=refused):
        initial_policy(adapt_cfg)
    with pytest.raises(RuntimeError, match=refused):
        load_evaluated_policy(evaluate_cfg)


def test_a_damaged_es_checkpoint_is_refused_naming_it(make_cfg):
    cfg = make_cfg("task=es_bench", "preset=smoke")
    run_task(cfg)
    path = Checkpointer(es_bench.state_dir(cfg)).path
    assert flip_bytes_in_entries(path, lambda name: name == "theta.npy") == 1
    damaged = rf"^checkpoint {re.escape(str(path))} does not match its checksum .*; delete it"
    with pytest.raises(RuntimeError, match=damaged):
        run_task(cfg)
    # One without its checksum (copied alone, or from before checksums) is not trusted either.
    Path(f"{path}.sha256").unlink()
    with pytest.raises(RuntimeError, match=rf"^checkpoint {re.escape(str(path))} has no checksum"):
        run_task(cfg)


@pytest.mark.parametrize("killed", ["before the checkpoint", "before its checksum"])
def test_a_checkpoint_write_killed_between_its_two_files_leaves_a_whole_pair(
    tmp_path, monkeypatch, killed
):
    path = tmp_path / "es_state.npz"
    write_checked(path, b"old")
    real_write = checksums.atomic_write_bytes

    def write_then_die(target: Path, data: bytes) -> None:
        if killed == "before its checksum":
            real_write(target, data)
        raise KeyboardInterrupt  # the process ends here

    monkeypatch.setattr(checksums, "atomic_write_bytes", write_then_die)
    with pytest.raises(KeyboardInterrupt):
        write_checked(path, b"new")
    expected = b"old" if killed == "before the checkpoint" else b"new"
    assert read_checked(path, "start over") == expected


def test_a_truncated_manifest_is_refused_naming_it(make_cfg):
    cfg = make_cfg(*BC)
    root = fake_demos(dataset_dir(cfg.task.data, cfg.seed, cfg.paths.data_dir))
    manifest = root / MANIFEST
    manifest.write_bytes(manifest.read_bytes()[: manifest.stat().st_size // 2])
    named = rf"{re.escape(str(manifest))} is damaged \(.*\); delete {re.escape(str(root))} and"
    with pytest.raises(CorruptShardError, match=named):
        run_task(cfg)


def test_a_garbage_store_is_refused_naming_it(make_cfg, tmp_path):
    db = tmp_path / "mlflow.db"
    db.write_bytes(b"not a database " * 512)
    named = rf"^tracking store {re.escape(str(db))} is not a readable sqlite database .*aside"
    with pytest.raises(RuntimeError, match=named):
        run_task(make_cfg("task=es_bench", "preset=smoke"))
