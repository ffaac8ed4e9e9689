"""The optimizer's explicit state: everything needed to continue bit for bit."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class ESState:
    theta: np.ndarray
    rng_state: dict[str, Any]
    iteration: int = 0
    adam_m: np.ndarray | None = None
    adam_v: np.ndarray | None = None
    best_value: float = float("-inf")
    evaluations: int = 0
    # Cumulative across resumes, for reporting only: it never feeds back into the iterates.
    wall_time_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    def replace(self, **changes: Any) -> ESState:
        return dataclasses.replace(self, **changes)

    @property
    def dim(self) -> int:
        return int(self.theta.size)
