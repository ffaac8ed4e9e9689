"""A LightningDataModule over the memory-mapped demonstration shards."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler, Subset

from gfpas.driving.dataset import DemoSplit
from gfpas.models.balance import BalanceConfig, balance_weights


class FrameDataset(Dataset):
    """(uint8 HWC frame, float32 labels) pairs; conversion to float happens in the model, in
    batches, so loading moves 40 KB a frame and nothing else."""

    def __init__(self, split: DemoSplit) -> None:
        self.split = split

    def __len__(self) -> int:
        return len(self.split)

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        frame, label = self.split[index]
        return torch.from_numpy(np.array(frame)), torch.from_numpy(
            np.array(label, dtype=np.float32)
        )


def channel_statistics(split: DemoSplit, samples: int = 2000, seed: int = 0) -> tuple[list, list]:
    """Per-channel mean and std (0-255 scale) from up to `samples` training frames."""
    rng = np.random.default_rng(seed)
    count = min(samples, len(split))
    picks = np.sort(rng.choice(len(split), size=count, replace=False))
    frames = np.stack([split[int(i)][0] for i in picks]).astype(np.float64)
    mean = frames.mean(axis=(0, 1, 2))
    std = frames.std(axis=(0, 1, 2)) + 1e-3
    return mean.tolist(), std.tolist()


def evenly_spaced(length: int, count: int | None) -> np.ndarray:
    """`count` indices spread over range(length) (all of them if count is None or larger):
    consecutive frames are near duplicates, so a spread subset covers more driving."""
    if count is None or count >= length:
        return np.arange(length)
    return np.linspace(0, length - 1, count).round().astype(np.int64)


def epoch_seed(seed: int, epoch: int) -> int:
    """An independent seed for each (seed, epoch)."""
    return int(np.random.SeedSequence([seed, epoch]).generate_state(1)[0])


class EpochShuffle(Sampler[int]):
    """A random order of range(length) that is a function of (seed, epoch) alone; with
    `weights`, `length` indices drawn with replacement in proportion to them instead.

    Lightning calls `set_epoch` at the start of every epoch (as for a DistributedSampler), a
    resumed training included, so the epoch a training resumes at is shuffled as it was in the
    uninterrupted one. A generator carried from epoch to epoch (DataLoader(shuffle=True,
    generator=...)) starts afresh in the resumed process, which shuffles epoch e like epoch 0.
    """

    def __init__(self, length: int, seed: int, weights: np.ndarray | None = None) -> None:
        self.length = length
        self.seed = seed
        self.weights = None if weights is None else torch.as_tensor(weights, dtype=torch.float64)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return self.length

    def __iter__(self) -> Iterator[int]:
        generator = torch.Generator().manual_seed(epoch_seed(self.seed, self.epoch))
        if self.weights is None:
            return iter(torch.randperm(self.length, generator=generator).tolist())
        drawn = torch.multinomial(self.weights, self.length, replacement=True, generator=generator)
        return iter(drawn.tolist())


class DemoDataModule(L.LightningDataModule):
    """Train/val/test loaders; `limits` caps a split's frames (evenly spaced), as the search's
    children train on a subset to keep a child training short; `extra_train` shards (DAgger's
    relabelled frames) join the training split; `balance` oversamples a rare action in
    training."""

    def __init__(
        self,
        root: str | Path,
        batch_size: int = 64,
        num_workers: int = 0,
        seed: int = 0,
        limits: dict[str, int | None] | None = None,
        extra_train: tuple[Path, ...] = (),
        balance: BalanceConfig | None = None,
    ):
        super().__init__()
        self.root = Path(root)
        self.batch_size = batch_size
        self.num_workers = num_workers
        self.seed = seed
        self.limits = limits or {}
        self.balance = balance
        self.splits = {
            name: DemoSplit(self.root, name, tuple(extra_train) if name == "train" else ())
            for name in ("train", "val", "test")
        }
        for name, split in self.splits.items():
            if len(split) == 0:
                raise ValueError(f"dataset {self.root} has no {name} frames: collect more episodes")

    def _loader(self, split: str, shuffle: bool) -> DataLoader:
        frames = FrameDataset(self.splits[split])
        picks = evenly_spaced(len(frames), self.limits.get(split))
        weights = None
        if shuffle and self.balance is not None:
            weights = balance_weights(self.splits[split].column("labels")[picks], self.balance)
        return DataLoader(
            frames if len(picks) == len(frames) else Subset(frames, picks.tolist()),
            batch_size=self.batch_size,
            sampler=EpochShuffle(len(picks), self.seed, weights) if shuffle else None,
            num_workers=self.num_workers,
            # Each pass over a loader draws a seed for its worker processes (which draw nothing
            # from it): from this generator, not from torch's global one, which dropout uses
            # and EpochSeeding seeds per epoch; Lightning starts a fit's first pass before
            # that seeding, later passes after it, so a global draw would shift dropout's
            # masks in a resumed training.
            generator=torch.Generator().manual_seed(self.seed),
            persistent_workers=self.num_workers > 0,
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", shuffle=False)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", shuffle=False)
