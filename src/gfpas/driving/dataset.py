"""Demonstration shards: memory-mappable uint8 frames, labels and per-frame metadata.

Layout of a dataset directory:

    manifest.json              counts, config, shards with their checksums (written last)
    train/shard-00000/         frames.npy (N,66,200,3) uint8, labels.npy (N,3) float32,
                               episode.npy, step.npy, road.npy, condition.npy,
                               lateral_offset.npy, speed.npy, shard.json (sha256 per file)
    val/...  test/...

A shard is written into a temporary directory and renamed into place when complete, so a
killed collection never leaves a half-written shard looking complete; a shard whose files do
not match the checksums in its shard.json is named in a CorruptShardError. Readers check the
shards against the manifest's checksums before they use a dataset (once: `verified.json`
records the check).
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gfpas.atomic import atomic_directory, atomic_write_text
from gfpas.driving.conditions import CONDITIONS
from gfpas.driving.domains import ROADS

SPLITS = ("train", "val", "test")
ARRAYS = ("frames", "labels", "episode", "step", "road", "condition", "lateral_offset", "speed")
SHARD_FILE = "shard.json"
MANIFEST = "manifest.json"
VERIFIED = "verified.json"


class CorruptShardError(RuntimeError):
    pass


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def episode_seed(seed: int, split: str, episode: int) -> int:
    """Independent, reproducible seeds per (split, episode): no episode is in two splits."""
    code = SPLITS.index(split)
    return int(np.random.SeedSequence([seed, code, episode]).generate_state(1)[0])


def shard_dir(root: Path, split: str, index: int) -> Path:
    return Path(root) / split / f"shard-{index:05d}"


class ShardWriter:
    """Accumulates frames of one shard in memory, then writes them atomically."""

    def __init__(self) -> None:
        self.columns: dict[str, list] = {name: [] for name in ARRAYS}

    def add(self, frame, label, episode, step, road, condition, lateral_offset, speed) -> None:
        row = (
            frame,
            label,
            episode,
            step,
            ROADS.index(road),
            CONDITIONS.index(condition),
            lateral_offset,
            speed,
        )
        for name, value in zip(ARRAYS, row, strict=True):
            self.columns[name].append(value)

    def __len__(self) -> int:
        return len(self.columns["frames"])

    def recorder(self, episode: int, label: Callable[[np.ndarray], np.ndarray]):
        """An `on_step` for `run_episode` that adds every step of `episode`: the observation
        the action was chosen from, labelled `label(action)`, and the state before the step."""
        step = 0

        def record(observation: np.ndarray, action: np.ndarray, info: dict) -> None:
            nonlocal step
            pre = info["pre"]
            self.add(observation, label(action), episode, step, info["road"],
                     info["condition"], pre["lateral_offset"], pre["speed"])  # fmt: skip
            step += 1

        return record

    def arrays(self) -> dict[str, np.ndarray]:
        dtypes = {
            "frames": np.uint8,
            "labels": np.float32,
            "episode": np.int32,
            "step": np.int32,
            "road": np.uint8,
            "condition": np.uint8,
            "lateral_offset": np.float32,
            "speed": np.float32,
        }
        out = {}
        for name in ARRAYS:
            values = self.columns[name]
            out[name] = np.asarray(values, dtype=dtypes[name])
        if not len(self):
            out["frames"] = out["frames"].reshape(0, 66, 200, 3)
            out["labels"] = out["labels"].reshape(0, 3)
        return out

    def write(self, final: Path, summary: dict) -> dict:
        with atomic_directory(final) as tmp:
            checksums = {}
            for name, array in self.arrays().items():
                path = tmp / f"{name}.npy"
                np.save(path, array)
                checksums[path.name] = sha256(path)
            record = {**summary, "frames": len(self), "checksums": checksums}
            (tmp / SHARD_FILE).write_text(json.dumps(record, indent=1))
        return record


def read_shard_record(path: Path) -> dict | None:
    """The shard's record if the shard is complete (renamed into place), else None."""
    record = Path(path) / SHARD_FILE
    return json.loads(record.read_text()) if record.exists() else None


def verify_shard(path: Path) -> dict:
    """Check every file of a complete shard against its checksum; returns its record."""
    path = Path(path)
    record = read_shard_record(path)
    if record is None:
        raise CorruptShardError(f"shard {path} has no {SHARD_FILE}: it is not complete")
    for name, expected in record["checksums"].items():
        file = path / name
        if not file.exists():
            raise CorruptShardError(f"shard {path} is missing {name}")
        if sha256(file) != expected:
            raise CorruptShardError(
                f"shard {path}: {name} does not match its checksum (sha256 {expected[:12]}…); "
                f"delete {path} and run the collection again to re-collect it"
            )
    return record


def _file_stamp(path: Path) -> list[int] | None:
    try:
        stat = path.stat()
    except FileNotFoundError:
        return None
    return [stat.st_size, stat.st_mtime_ns]


def _redo(root: Path) -> str:
    return f"delete {root} and it is collected again (by task=collect or the task needing it)"


def read_manifest(root: Path) -> tuple[bytes, dict]:
    """The bytes and the content of the dataset's manifest; CorruptShardError naming it if it
    is not a whole one (a copy cut short, an edit gone wrong)."""
    path = Path(root) / MANIFEST
    data = path.read_bytes()
    try:
        manifest = json.loads(data)
    except ValueError as error:  # not JSON (JSONDecodeError), or not text
        problem = str(error)
    else:
        if isinstance(manifest, dict) and isinstance(manifest.get("shards"), list):
            return data, manifest
        problem = "it holds no list of shards"
    raise CorruptShardError(f"dataset {root}: {path} is damaged ({problem}); {_redo(root)}")


def _recorded_stamp(marker: Path) -> object:
    """What `verified.json` records; None if it is missing or damaged, so the check is redone
    (it only ever saves work)."""
    try:
        return json.loads(marker.read_text())
    except (FileNotFoundError, ValueError):
        return None


def verify_dataset(root: Path) -> None:
    """Check every shard file the manifest lists against the manifest's sha256; raises a
    CorruptShardError naming the first damaged or missing file.

    Hashing a dataset reads all of it, so a passed check is recorded in `verified.json`: the
    manifest's digest and each file's size and mtime. While those are unchanged the check is
    not repeated, so it costs a stat per file after the first reader; a file rewritten since
    (bytes flipped in place included) changes its mtime and is hashed again.
    """
    root = Path(root)
    manifest_bytes, manifest = read_manifest(root)
    expected = {
        Path(entry["path"]) / name: digest
        for entry in manifest["shards"]
        for name, digest in entry["checksums"].items()
    }
    stamp = {
        "manifest_sha256": hashlib.sha256(manifest_bytes).hexdigest(),
        "files": {str(rel): _file_stamp(root / rel) for rel in expected},
    }
    marker = root / VERIFIED
    if _recorded_stamp(marker) == stamp:
        return
    advice = _redo(root)
    for rel, digest in expected.items():
        file = root / rel
        if stamp["files"][str(rel)] is None:
            raise CorruptShardError(f"dataset {root}: shard file {file} is missing; {advice}")
        if sha256(file) != digest:
            raise CorruptShardError(
                f"dataset {root}: shard file {file} does not match its sha256 in {MANIFEST} "
                f"({digest[:12]}…), so the dataset is damaged; {advice}"
            )
    atomic_write_text(marker, json.dumps(stamp))


def remove_partial_shards(root: Path) -> int:
    """Delete temporary shard directories a killed collection left behind (named
    `.shard-N.*.tmp` by atomic_directory, `.shard-N.tmp-PID` by earlier versions)."""
    removed = 0
    for split in SPLITS:
        for tmp in (Path(root) / split).glob(".shard-*.tmp*"):
            shutil.rmtree(tmp, ignore_errors=True)
            removed += 1
    return removed


@dataclass
class DemoSplit:
    """One split of a dataset, memory-mapped: frames stay on disk until indexed."""

    root: Path
    split: str
    # Complete shard directories outside the dataset appended to this split (DAgger's
    # relabelled frames), verified against their checksums.
    extra_shards: tuple[Path, ...] = ()

    def __post_init__(self) -> None:
        verify_dataset(self.root)
        _, manifest = read_manifest(self.root)
        self.manifest = manifest
        paths = [
            Path(self.root) / entry["path"]
            for entry in manifest["shards"]
            if entry["split"] == self.split and entry["frames"] > 0
        ]
        for extra in self.extra_shards:
            if verify_shard(Path(extra))["frames"] > 0:
                paths.append(Path(extra))
        self.shards = [
            {name: np.load(path / f"{name}.npy", mmap_mode="r") for name in ARRAYS}
            for path in paths
        ]
        sizes = [len(shard["frames"]) for shard in self.shards]
        self.offsets = np.cumsum([0, *sizes])

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def column(self, name: str) -> np.ndarray:
        if not self.shards:
            return np.zeros(0)
        return np.concatenate([np.asarray(shard[name]) for shard in self.shards])

    def __getitem__(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        if not 0 <= index < len(self):
            raise IndexError(index)
        shard = int(np.searchsorted(self.offsets, index, side="right") - 1)
        local = index - self.offsets[shard]
        return np.asarray(self.shards[shard]["frames"][local]), np.asarray(
            self.shards[shard]["labels"][local]
        )
