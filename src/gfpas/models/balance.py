"""Oversampling of a rare action in training: `task.balance` of task=bc and its weights.

A light module (numpy only): the task configs import the schema without loading torch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gfpas.driving.actions import LABELS


@dataclass
class BalanceConfig:
    """`task.balance` of task=bc: frames whose `label` is at least `threshold` make up `share`
    of each training epoch (drawn with replacement); share 0 shuffles plainly."""

    label: str = "brake"
    threshold: float = 0.5
    share: float = 0.0

    def __post_init__(self) -> None:
        if self.label not in LABELS:
            raise ValueError(
                f"task.balance.label={self.label!r} is not allowed: one of {', '.join(LABELS)}"
            )
        if not 0.0 <= self.share < 1.0:
            raise ValueError(f"task.balance.share={self.share!r} is not allowed: must be in [0, 1)")


def balance_weights(labels: np.ndarray, balance: BalanceConfig) -> np.ndarray | None:
    """Per-frame sampling weights under `balance` for (N, 3) `labels`; None (plain shuffling)
    when there is no rare frame, or they already make up `share`."""
    rare = labels[:, LABELS.index(balance.label)] >= balance.threshold
    count = int(rare.sum())
    if count == 0 or count == len(rare) or count / len(rare) >= balance.share:
        return None
    return np.where(rare, balance.share / count, (1.0 - balance.share) / (len(rare) - count))
