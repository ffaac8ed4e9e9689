"""Training the search's children, each at most once per (ArchSpec, dataset, training config).

A child is trained by behavioural cloning on a fixed, evenly spaced subset of the
demonstrations; its record (R1, loss histories, parameters, seconds) is written atomically to
the cache directory, which outlives the run, so a restarted or a second search reuses it. Each
cache file carries the sha256 of its record, checked on every read: a truncated or edited
file is a miss (the child is trained again and the file rewritten), never a crash of the
search nor an R1 taken on trust.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import lightning as L

from gfpas.atomic import atomic_write_text
from gfpas.identity import digest
from gfpas.models.arch import ArchSpec
from gfpas.models.builder import parameter_count
from gfpas.models.cloning import BehaviouralCloning, LossHistory, r1
from gfpas.models.data import DemoDataModule
from gfpas.search.config import ChildTrainingConfig

log = logging.getLogger(__name__)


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

    @property
    def overfits(self) -> bool:
        """The paper's check (Sec. 4.1: "we track the loss reduction of both validation and
        training sets between the first and the last epoch to avoid overfitting"): the
        training loss fell from the first epoch to the last while the validation loss did
        not."""
        train, val = self.train_total, self.val_total
        if min(len(train), len(val)) < 2:
            return False
        return train[-1] < train[0] and val[-1] >= val[0]


class ChildTrainer:
    """Trains children on one dataset with one training config; answers from the cache first."""

    def __init__(
        self,
        data_root: Path,
        channel_stats: tuple[list[float], list[float]],
        cfg: ChildTrainingConfig,
        cache_dir: Path,
        seed: int,
        accelerator: str = "auto",
    ) -> None:
        # `accelerator`: Lightning's (gfpas.device); not part of a child's cache key.
        self.accelerator = accelerator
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

    def epochs(self, spec: ArchSpec, epochs: int | None = None) -> int:
        """The epochs the child trains: `epochs` where given (a successive-halving screen's
        short training), else the config's rule for its depth."""
        return epochs or self.cfg.epochs_for(len(spec.conv) + len(spec.fc))

    def key(self, spec: ArchSpec, epochs: int | None = None) -> str:
        # The training this child gets: its own epochs, not the rule (with epochs_per_layer 0,
        # the keys of the children trained before the rule existed).
        training = asdict(self.cfg)
        del training["epochs_per_layer"]
        training["epochs"] = self.epochs(spec, epochs)
        return digest(
            {
                "arch": spec.canonical(),
                "dataset": self.data_root.name,
                "training": training,
                "seed": self.seed,
            }
        )

    def _path(self, key: str) -> Path:
        return self.cache_dir / f"{key}.json"

    def cached(self, spec: ArchSpec, epochs: int | None = None) -> ChildRecord | None:
        key = self.key(spec, epochs)
        path = self._path(key)
        if not path.exists():
            return None
        return read_record(path, key)

    def train(self, spec: ArchSpec, epochs: int | None = None) -> tuple[ChildRecord, bool]:
        """(record, cache hit?) of the child trained `self.epochs(spec, epochs)` epochs.
        Raises ArchitectureError if the child cannot be built."""
        record = self.cached(spec, epochs)
        if record is not None:
            return record, True
        params = parameter_count(spec)
        started = time.perf_counter()
        L.seed_everything(self.seed, workers=True, verbose=False)
        mean, std = self.channel_stats
        model = BehaviouralCloning(spec.to_dict(), mean, std, lr=self.cfg.lr)
        history = LossHistory()
        trainer = L.Trainer(
            max_epochs=self.epochs(spec, epochs),
            accelerator=self.accelerator,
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
            key=self.key(spec, epochs),
            arch=spec.canonical(),
            params=params,
            r1=r1(history.val_total),
            val_total=history.val_total,
            train_total=history.train_total,
            seconds=time.perf_counter() - started,
        )
        self.store(record)
        log.info(
            "child %s (%s parameters, %d epochs): R1 %.4f in %.1f s%s",
            record.arch,
            f"{params:,}",
            len(record.val_total),
            record.r1,
            record.seconds,
            "; it overfits (training loss fell, validation loss did not)"
            if record.overfits
            else "",
        )
        return record, False

    def store(self, record: ChildRecord) -> None:
        """Write `record` to the cache (a child trained elsewhere: on a backend's worker)."""
        payload = record.to_json()
        stored = {"record": payload, "sha256": _checksum(payload)}
        atomic_write_text(self._path(record.key), json.dumps(stored))


def _checksum(payload: dict[str, Any]) -> str:
    """sha256 of the record's canonical JSON (sorted keys), which a reader recomputes from the
    parsed record: JSON round-trips its strings, ints and floats exactly."""
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def read_record(path: Path, key: str) -> ChildRecord | None:
    """The record in cache file `path` if it is whole, matches its checksum and is the record
    of child `key`; else None (a miss), with a warning naming the file."""
    try:
        stored = json.loads(path.read_text())
        payload = stored["record"]
        if stored["sha256"] != _checksum(payload):
            problem = "its record does not match its sha256 (edited or damaged)"
        elif payload["key"] != key:
            problem = f"it holds the record of child {payload['key']}, not {key}"
        else:
            return ChildRecord(**payload)
    # ValueError: not JSON (a truncated file) or not UTF-8; KeyError/TypeError: not a record
    # of this format (a file from before checksums included).
    except (ValueError, KeyError, TypeError) as error:
        problem = f"it is not a readable record ({type(error).__name__}: {error})"
    log.warning("child cache file %s is not trusted: %s; training the child again", path, problem)
    return None
