"""Faults: a training killed and resumed is the uninterrupted training; concurrent writers
of one file never collide; damaged cache records and dataset shards are never trusted."""

from __future__ import annotations

import json
import logging
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from gfpas.atomic import atomic_file, atomic_write_bytes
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
from gfpas.models.arch import ArchSpec, ConvLayer, FcLayer
from gfpas.models.data import channel_statistics
from gfpas.search.children import ChildRecord, ChildTrainer, ChildTrainingConfig
from gfpas.tasks import run_task
from gfpas.tasks.collect import dataset_dir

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
                search._write(record)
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
