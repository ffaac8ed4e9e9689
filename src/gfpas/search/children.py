"""Training the search's children, each at most once per (ArchSpec, dataset, training config).

A child is trained by behavioural cloning on a fixed, evenly spaced subset of the
demonstrations; its record (R1, loss histories, parameters, seconds) is written atomically to
the cache directory, which outlives the run, so a restarted or a second search reuses it.
"""

from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import lightning as L

from gfpas.models.arch import ArchSpec
from gfpas.models.builder import parameter_count
from gfpas.models.cloning import BehaviouralCloning, LossHistory, r1
from gfpas.models.data import DemoDataModule
from gfpas.tracking.params import digest

log = logging.getLogger(__name__)


@dataclass
class ChildTrainingConfig:
    epochs: int = 5
    # Frames of the train / val splits a child sees (evenly spaced); null for all.
    train_frames: int | None = 1000
    val_frames: int | None = 400
    batch_size: int = 64
    lr: float = 1.0e-3

    def __post_init__(self) -> None:
        for key in ("epochs", "batch_size", "train_frames", "val_frames"):
            value = getattr(self, key)
            if value is not None and value < 1:
                raise ValueError(f"search.child.{key}={value!r} is not allowed: must be >= 1")
        if self.lr <= 0:
            raise ValueError(f"search.child.lr={self.lr!r} is not allowed: must be > 0")


@dataclass(frozen=True)
class ChildRecord:
    key: str
    arch: str
    params: int
    r1: float
    val_total: list[float]
    train_total: list[float]
    seconds: float

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


class ChildTrainer:
    """Trains children on one dataset with one training config; answers from the cache first."""

    def __init__(
        self,
        data_root: Path,
        channel_stats: tuple[list[float], list[float]],
        cfg: ChildTrainingConfig,
        cache_dir: Path,
        seed: int,
    ) -> None:
        self.data_root = Path(data_root)
        self.channel_stats = channel_stats
        self.cfg = cfg
        self.cache_dir = Path(cache_dir)
        self.seed = seed
        # One line per child from this module is enough; Lightning's per-fit banners are not.
        logging.getLogger("lightning.pytorch.utilities.rank_zero").setLevel(logging.WARNING)
        self.data = DemoDataModule(
            self.data_root,
            cfg.batch_size,
            0,
            seed,
            limits={"train": cfg.train_frames, "val": cfg.val_frames},
        )

    def key(self, spec: ArchSpec) -> str:
        return digest(
            {
                "arch": spec.canonical(),
                "dataset": self.data_root.name,
                "training": asdict(self.cfg),
                "seed": self.seed,
            }
        )

    def _path(self, key: str) -> Path:
        return self.cache_dir / f"{key}.json"

    def cached(self, spec: ArchSpec) -> ChildRecord | None:
        path = self._path(self.key(spec))
        if not path.exists():
            return None
        return ChildRecord(**json.loads(path.read_text()))

    def train(self, spec: ArchSpec) -> tuple[ChildRecord, bool]:
        """(record, cache hit?). Raises ArchitectureError if the child cannot be built."""
        record = self.cached(spec)
        if record is not None:
            return record, True
        params = parameter_count(spec)
        started = time.perf_counter()
        L.seed_everything(self.seed, workers=True, verbose=False)
        mean, std = self.channel_stats
        model = BehaviouralCloning(spec.to_dict(), mean, std, lr=self.cfg.lr)
        history = LossHistory()
        trainer = L.Trainer(
            max_epochs=self.cfg.epochs,
            accelerator="auto",
            devices=1,
            logger=False,
            callbacks=[history],
            enable_checkpointing=False,
            enable_model_summary=False,
            enable_progress_bar=False,
            num_sanity_val_steps=0,
        )
        trainer.fit(model, datamodule=self.data)
        record = ChildRecord(
            key=self.key(spec),
            arch=spec.canonical(),
            params=params,
            r1=r1(history.val_total),
            val_total=history.val_total,
            train_total=history.train_total,
            seconds=time.perf_counter() - started,
        )
        self._write(record)
        log.info(
            "child %s (%s parameters): R1 %.4f in %.1f s",
            record.arch,
            f"{params:,}",
            record.r1,
            record.seconds,
        )
        return record, False

    def _write(self, record: ChildRecord) -> None:
        self.cache_dir.mkdir(parents=True, exist_ok=True)
        path = self._path(record.key)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(record.to_json()))
        os.replace(tmp, path)
