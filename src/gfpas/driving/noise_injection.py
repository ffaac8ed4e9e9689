"""Noise injection while demonstrating (DART, Laskey et al. 2017; as in conditional imitation
learning, Codevilla et al. 2018): the car executes the expert's action plus temporally
correlated noise, and the dataset records the expert's clean action for the state it reached.

Pure expert driving only shows states on the expert's own path; a cloned policy that drifts
off it has never seen how to come back. With injected noise the car does drift, and every
frame of the drift is labelled with what the expert would do there: steer back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gfpas.driving.actions import MAX_ACCELERATION


@dataclass
class ActionNoiseConfig:
    """The noise added to the executed action (`task.noise` of task=collect)."""

    enabled: bool = True
    # Stationary standard deviations: steering in the action's [-1, 1] units (0.1 is 4.5°),
    # acceleration in m/s² (throttle − brake scaled by MAX_ACCELERATION). Measured on 8 source
    # episodes: the car's 95th-percentile distance from its lane centre grows from 0.83 m
    # (clean expert) to 1.43 m, with 1 crash in 8 episodes.
    steering_std: float = 0.1
    acceleration_std: float = 0.5
    # AR(1) coefficient per policy step (0.9 at 5 Hz: a drift lasts about two seconds).
    correlation: float = 0.9
    # The splits collected with noise; the target-domain test split stays clean.
    splits: list[str] = field(default_factory=lambda: ["train", "val"])

    def __post_init__(self) -> None:
        for key in ("steering_std", "acceleration_std"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"task.noise.{key}={value!r} is not allowed: a number >= 0")
        if not 0 <= self.correlation < 1:
            raise ValueError(
                f"task.noise.correlation={self.correlation!r} is not allowed: in [0, 1)"
            )
        allowed = ("train", "val", "test")
        if any(s not in allowed for s in self.splits):
            raise ValueError(
                f"task.noise.splits={list(self.splits)} is not allowed: a list drawn from "
                f"{list(allowed)}"
            )


class NoisyExpert:
    """A policy (observation, env) → executed action; `label` holds the expert's clean action
    of the last call, which is what a demonstration records."""

    def __init__(self, cfg: ActionNoiseConfig, seed: int) -> None:
        self.cfg = cfg
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, 0x4E01]))
        self.state = np.zeros(2)
        self.label: np.ndarray | None = None

    def __call__(self, observation: np.ndarray, env) -> np.ndarray:
        clean = env.expert_action()
        self.label = clean
        rho = self.cfg.correlation
        std = np.array([self.cfg.steering_std, self.cfg.acceleration_std / MAX_ACCELERATION])
        self.state = rho * self.state + math.sqrt(1 - rho**2) * std * self.rng.standard_normal(2)
        steering = float(np.clip(clean[0] + self.state[0], -1.0, 1.0))
        acceleration = float(np.clip(clean[1] - clean[2] + self.state[1], -1.0, 1.0))
        return np.array(
            [steering, max(acceleration, 0.0), max(-acceleration, 0.0)], dtype=np.float32
        )
