"""task=collect: shards, splits, resume after a kill, corrupt shards named."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gfpas.demonstrations import dataset_dir
from gfpas.driving.conditions import CONDITIONS, SOURCE_CONDITIONS, TARGET_CONDITIONS
from gfpas.driving.dataset import CorruptShardError, DemoSplit
from gfpas.tasks import run_task

SMALL = ["task=collect", "preset=smoke", "task.grid_samples=1"]


def shard_records(root: Path) -> dict[str, dict]:
    return {
        str(p.parent.relative_to(root)): json.loads(p.read_text())
        for p in sorted(root.glob("*/shard-*/shard.json"))
    }


def test_collection_writes_memory_mappable_splits_without_leakage(make_cfg, store):
    cfg = make_cfg(*SMALL)
    result = run_task(cfg)
    root = Path(result["dataset"])
    manifest = json.loads((root / "manifest.json").read_text())
    assert manifest["episodes"] == {"train": 2, "val": 1, "test": 1}
    for split in ("train", "val", "test"):
        data = DemoSplit(root, split)
        assert len(data) == manifest["frames"][split] > 0
        frame, label = data[len(data) - 1]
        assert frame.shape == (66, 200, 3) and frame.dtype == np.uint8
        assert (
            label.shape == (3,)
            and -1 <= label[0] <= 1
            and 0 <= label[1] <= 1
            and 0 <= label[2] <= 1
        )
        assert isinstance(data.shards[0]["frames"], np.memmap)
        conditions = {CONDITIONS[c] for c in data.column("condition")}
        allowed = TARGET_CONDITIONS if split == "test" else SOURCE_CONDITIONS
        assert conditions <= set(allowed)
        steps = data.column("step")
        assert steps[0] == 0 and np.all(np.diff(steps[data.column("episode") == 0]) == 1)
        assert np.all(data.column("speed") >= 0)
    seeds = {split: set() for split in ("train", "val", "test")}
    for record in shard_records(root).values():
        seeds[record["split"]].update(record["seeds"])
    assert not (
        seeds["train"] & seeds["val"]
        or seeds["train"] & seeds["test"]
        or seeds["val"] & seeds["test"]
    )
    run = store.get_run(
        store.search_runs([store.get_experiment_by_name("collect").experiment_id])[0].info.run_id
    )
    assert run.data.metrics["collect/frames"] == manifest["frames"]["total"]
    assert run.data.metrics["collect/expert_episodes"] == 3
    assert {a.path for a in store.list_artifacts(run.info.run_id)} >= {
        "sample_frames.png",
        "manifest.json",
    }
    assert (root / "sample_frames.png").stat().st_size > 1000


def test_a_killed_collection_resumes_to_the_same_dataset(tmp_path, make_cfg):
    args = [*SMALL, "task.train_episodes=6", "task.episodes_per_shard=1", "task.workers=1"]
    cfg = make_cfg(*args)
    root = dataset_dir(cfg.task, cfg.seed, cfg.paths.data_dir)
    env = {**os.environ, "GFPAS_ROOT": str(tmp_path)}
    env.pop("MLFLOW_TRACKING_URI", None)
    command = [sys.executable, "-m", "gfpas", *args]
    process = subprocess.Popen(
        command,
        cwd=tmp_path,
        env=env,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 120
    while not list(root.glob("train/shard-*/shard.json")) and time.time() < deadline:
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGKILL)  # the whole job, workers included
    process.wait()
    done_before = len(shard_records(root))
    assert 0 < done_before < 8  # 6 train + 1 val + 1 test shards
    # What a kill mid-write leaves: atomic_directory's temp directory, or an older version's.
    (root / "train" / ".shard-00007.k3x9q_7a.tmp").mkdir()
    (root / "train" / ".shard-00007.tmp-99999").mkdir()
    subprocess.run(command, cwd=tmp_path, env=env, check=True, capture_output=True)
    assert not list(root.glob("*/.shard-*"))
    resumed = shard_records(root)
    assert len(resumed) == 8

    fresh_root = tmp_path / "fresh"
    subprocess.run(
        [*command, "tracking.enabled=false"],
        cwd=tmp_path,
        check=True,
        capture_output=True,
        env={**env, "GFPAS_ROOT": str(fresh_root)},
    )
    fresh = shard_records(fresh_root / root.relative_to(tmp_path))
    assert {k: v["checksums"] for k, v in resumed.items()} == {
        k: v["checksums"] for k, v in fresh.items()
    }


def test_a_corrupt_shard_is_named(make_cfg):
    cfg = make_cfg(*SMALL)
    root = Path(run_task(cfg)["dataset"])
    labels = root / "train" / "shard-00000" / "labels.npy"
    data = bytearray(labels.read_bytes())
    data[-1] ^= 0xFF
    labels.write_bytes(bytes(data))
    with pytest.raises(CorruptShardError, match=r"train/shard-00000: labels\.npy does not match"):
        run_task(make_cfg(*SMALL))


def test_noise_injected_collection_records_the_experts_clean_action(make_cfg, tmp_path):
    from gfpas.demonstrations import collect_shard, plan_shards
    from gfpas.driving.env import DriveEnv, as_domain
    from gfpas.driving.noise_injection import ActionNoiseConfig, NoisyExpert

    cfg = make_cfg(*SMALL)
    job = next(j for j in plan_shards(cfg.task, cfg.seed) if j["split"] == "train")
    assert job["noise"] is not None  # train episodes are noisy by default
    from omegaconf import OmegaConf

    domain = {**OmegaConf.to_container(cfg.task.source), "episode_s": float(cfg.task.episode_s)}
    job.update(path=str(tmp_path / "shard"), domain_config=dict(domain))
    collect_shard(job)
    labels = np.load(tmp_path / "shard" / "labels.npy")
    # Replay the first episode: at every state the recorded label is the expert's action
    # there, while the car executed that action plus the noise.
    env = DriveEnv(as_domain(dict(domain)))
    policy = NoisyExpert(ActionNoiseConfig(**job["noise"]), job["seeds"][0])
    env.reset(seed=job["seeds"][0])
    executed, recorded = [], []
    for _ in range(env.max_steps):
        clean = env.expert_action()
        action = policy(None, env)
        assert np.array_equal(policy.label, clean)
        executed.append(action)
        recorded.append(policy.label)
        *_, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    assert np.array_equal(labels[: len(recorded)], np.array(recorded))
    assert not np.allclose(np.array(executed), np.array(recorded), atol=1e-3)
    # The test split stays clean.
    test_job = next(j for j in plan_shards(cfg.task, cfg.seed) if j["split"] == "test")
    assert test_job["noise"] is None


def test_injected_noise_has_the_configured_size():
    from gfpas.driving.noise_injection import ActionNoiseConfig, NoisyExpert

    class Still:  # an env whose expert always says: straight, no throttle, no brake
        def expert_action(self):
            return np.zeros(3, dtype=np.float32)

    policy = NoisyExpert(ActionNoiseConfig(steering_std=0.1, correlation=0.9), seed=3)
    steering = np.array([policy(None, Still())[0] for _ in range(20_000)])
    assert steering.std() == pytest.approx(0.1, rel=0.1)
    # Correlated over steps: a drift, not white noise.
    assert np.corrcoef(steering[:-1], steering[1:])[0, 1] == pytest.approx(0.9, abs=0.05)
    with pytest.raises(ValueError, match=r"task\.noise\.correlation=1\.0"):
        ActionNoiseConfig(correlation=1.0)
