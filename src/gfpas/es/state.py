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
    # Multiplies the schedule's step size a_k; a run's hooks shrink it (adaptation's safeguard
    # does, each time it takes a step back).
    step_scale: float = 1.0
    # Cumulative across resumes, for reporting only: it never feeds back into the iterates.
    wall_time_s: float = 0.0
    # What the loop's hooks keep beside the optimizer's state: JSON values, or numpy arrays
    # (the checkpoint stores those as arrays).
    extra: dict[str, Any] = field(default_factory=dict)

    def replace(self, **changes: Any) -> ESState:
        return dataclasses.replace(self, **changes)

    @property
    def dim(self) -> int:
        return int(self.theta.size)
