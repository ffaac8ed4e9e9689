"""The demonstrations stage: the expert's episodes in shards (train/val from the source
domain, test from the held-out target conditions), named by their identity, collected on all
cores, resumable shard by shard. `ensure_dataset` is how every later stage gets them: collected
first when they are not complete on disk. `task=collect` (tasks/collect.py) tracks a
collection in MLflow."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from gfpas.atomic import atomic_write_text
from gfpas.driving.conditions import CONDITIONS
from gfpas.driving.dataset import (
    MANIFEST,
    SPLITS,
    ShardWriter,
    episode_seed,
    read_shard_record,
    remove_partial_shards,
    shard_dir,
    verify_shard,
)
from gfpas.driving.domains import ROADS
from gfpas.driving.env import DriveEnv, as_domain
from gfpas.driving.frame import frame_format
from gfpas.driving.noise_injection import ActionNoiseConfig, NoisyExpert
from gfpas.driving.rollout import expert_policy, run_episode
from gfpas.driving.safety import SafetyCounters
from gfpas.identity import digest
from gfpas.progress import ProgressLine
from gfpas.stages import can_spawn_workers, stage_lock
from gfpas.workers import worker_pool

log = logging.getLogger(__name__)


def dataset_identity(task: DictConfig, seed: int) -> dict[str, Any]:
    keys = (
        "source",
        "target",
        "train_episodes",
        "val_episodes",
        "test_episodes",
        "episode_s",
        "episodes_per_shard",
        "noise",
    )
    tree = OmegaConf.to_container(task, resolve=True, enum_to_str=True)
    # The frame's format too: a camera that draws differently makes other demonstrations.
    return {"seed": seed, "camera": frame_format(), **{k: tree[k] for k in keys}}


def plan_shards(task: DictConfig, seed: int) -> list[dict[str, Any]]:
    counts = {"train": task.train_episodes, "val": task.val_episodes, "test": task.test_episodes}
    per_shard = task.episodes_per_shard
    noise = OmegaConf.to_container(task.noise, resolve=True)
    jobs = []
    for split, episodes in counts.items():
        domain = "target" if split == "test" else "source"
        for index, first in enumerate(range(0, episodes, per_shard)):
            ids = list(range(first, min(first + per_shard, episodes)))
            jobs.append(
                {
                    "split": split,
                    "index": index,
                    "episodes": ids,
                    "domain": domain,
                    "seeds": [episode_seed(seed, split, e) for e in ids],
                    "noise": noise if noise["enabled"] and split in noise["splits"] else None,
                }
            )
    return jobs


def domain_of(task: DictConfig, which: str) -> dict[str, Any]:
    domain = OmegaConf.to_container(task[which], resolve=True, enum_to_str=True)
    return {**domain, "episode_s": float(task.episode_s)}


def collect_shard(job: dict[str, Any]) -> dict[str, Any]:
    """Drive the expert through one shard's episodes and write the shard (worker process)."""
    env = DriveEnv(as_domain(job["domain_config"]))
    writer = ShardWriter()
    counters = SafetyCounters()
    crashed = 0
    noise = ActionNoiseConfig(**job["noise"]) if job["noise"] else None
    for episode, seed in zip(job["episodes"], job["seeds"], strict=True):
        policy = NoisyExpert(noise, seed) if noise else expert_policy
        # With noise the car executed the noisy action; the label is the expert's clean one.
        label = (lambda action, policy=policy: policy.label) if noise else (lambda action: action)
        record = writer.recorder(episode, label)
        result = run_episode(env, seed, policy, on_step=record)
        counters.add(result.counters)
        crashed += int(result.crashed)
    summary = {
        "split": job["split"],
        "episodes": job["episodes"],
        "seeds": job["seeds"],
        "crashed_episodes": crashed,
        "safety": counters.to_dict(),
    }
    return writer.write(Path(job["path"]), summary)


def dataset_dir(task: DictConfig, seed: int, data_dir: str | Path) -> Path:
    """Where the dataset that `task` (a collect config) describes lives: keyed by its identity."""
    return Path(data_dir) / "demos" / digest(dataset_identity(task, seed))


def build_dataset(
    task: DictConfig, seed: int, data_dir: str | Path, progress_every_s: float = 5.0
) -> dict:
    """Collect the shards `task` describes that are not on disk yet; returns a summary."""
    root = dataset_dir(task, seed, data_dir)
    root.mkdir(parents=True, exist_ok=True)
    removed = remove_partial_shards(root)
    if removed:
        log.info("removed %d half-written shard(s) left by an interrupted collection", removed)
    jobs = plan_shards(task, seed)
    domains = {"source": domain_of(task, "source"), "target": domain_of(task, "target")}
    records: dict[int, dict] = {}
    todo = []
    for number, job in enumerate(jobs):
        job["path"] = str(shard_dir(root, job["split"], job["index"]))
        job["domain_config"] = domains[job["domain"]]
        if read_shard_record(Path(job["path"])) is not None:
            records[number] = verify_shard(Path(job["path"]))  # raises, naming a corrupt shard
        else:
            todo.append((number, job))
    log.info(
        "dataset %s: %d shards, %d already collected, %d to collect",
        root,
        len(jobs),
        len(records),
        len(todo),
    )
    started = time.perf_counter()
    frames_new = 0
    progress = ProgressLine(
        len(jobs), "collect shards", every_s=progress_every_s, start=len(records)
    )
    if todo and task.workers > 1 and len(todo) > 1 and can_spawn_workers():
        with worker_pool(min(task.workers, len(todo))) as pool:
            futures = {number: pool.submit(collect_shard, job) for number, job in todo}
            for number, future in futures.items():
                records[number] = future.result()
                frames_new += records[number]["frames"]
                rate = frames_new / (time.perf_counter() - started)
                progress.update(len(records), frames_per_s=rate)
    else:
        for number, job in todo:
            records[number] = collect_shard(job)
            frames_new += records[number]["frames"]
            progress.update(len(records), frames_per_s=frames_new / (time.perf_counter() - started))
    elapsed = time.perf_counter() - started
    manifest = _write_manifest(root, task, seed, jobs, records)
    expert = SafetyCounters()
    crashed = episodes = 0
    for number, record in records.items():
        if jobs[number]["split"] != "test":
            expert.add(SafetyCounters.from_dict(record["safety"]))
            crashed += record["crashed_episodes"]
            episodes += len(record["episodes"])
    log.info("collected %s: %s", root, json.dumps(manifest["frames"]))
    return {
        "root": root,
        "metrics": {
            "collect/frames": manifest["frames"]["total"],
            "collect/frames_collected": frames_new,
            "collect/frames_per_s": frames_new / elapsed if frames_new else 0.0,
            "collect/shards_reused": len(jobs) - len(todo),
            "collect/expert_episodes": episodes,
            "collect/expert_crash_free_pct": 100.0 * (episodes - crashed) / max(episodes, 1),
            "collect/expert_lane_violations_per_km": expert.per_km(expert.lane_violations),
            "collect/expert_km": expert.km,
        },
    }


def ensure_dataset(
    task: DictConfig, seed: int, data_dir: str | Path, progress_every_s: float = 5.0
) -> Path:
    """The dataset `task` describes, collected first if it is not complete on disk."""
    root = dataset_dir(task, seed, data_dir)
    with stage_lock(root):
        if not (root / MANIFEST).exists():
            log.info(
                "demonstrations %s are not on disk yet: collecting them (task=collect) first", root
            )
            build_dataset(task, seed, data_dir, progress_every_s)
    return root


def _write_manifest(root: Path, task: DictConfig, seed: int, jobs: list, records: dict) -> dict:
    shards = []
    for number, job in enumerate(jobs):
        record = records[number]
        shards.append(
            {
                "split": job["split"],
                "index": job["index"],
                "path": str(Path(job["path"]).relative_to(root)),
                "frames": record["frames"],
                "episodes": job["episodes"],
                "checksums": record["checksums"],
            }
        )
    frames = {split: sum(s["frames"] for s in shards if s["split"] == split) for split in SPLITS}
    frames["total"] = sum(frames.values())
    manifest = {
        "frames": frames,
        "episodes": {
            split: sum(len(s["episodes"]) for s in shards if s["split"] == split)
            for split in SPLITS
        },
        "identity": dataset_identity(task, seed),
        "roads": list(ROADS),
        "conditions": list(CONDITIONS),
        "labels": ["steering", "throttle", "brake"],
        "shards": shards,
    }
    atomic_write_text(root / MANIFEST, json.dumps(manifest, indent=1))
    return manifest
