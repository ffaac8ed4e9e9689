"""The policy's action (steering, throttle, brake) and highway-env's continuous command.

A policy emits steering ∈ [-1, 1], throttle ∈ [0, 1] and brake ∈ [0, 1] (the paper's three
regression targets). highway-env's ContinuousAction takes [acceleration, steering] ∈ [-1, 1]²,
mapped linearly onto ±MAX_ACCELERATION m/s² and ±MAX_STEERING rad.
"""

from __future__ import annotations

import numpy as np

# The action's components, in order: the three regression targets.
LABELS = ("steering", "throttle", "brake")
MAX_ACCELERATION = 5.0  # m/s², highway-env's default acceleration_range
MAX_STEERING = np.pi / 4  # rad, highway-env's default steering_range


def to_command(action: np.ndarray) -> np.ndarray:
    """(steering, throttle, brake) → highway-env's normalised [acceleration, steering]."""
    steering, throttle, brake = (float(x) for x in np.asarray(action, dtype=np.float64))
    throttle = min(max(throttle, 0.0), 1.0)
    brake = min(max(brake, 0.0), 1.0)
    return np.array([throttle - brake, min(max(steering, -1.0), 1.0)])


def from_vehicle_command(acceleration: float, steering: float) -> np.ndarray:
    """A vehicle command in m/s² and rad → (steering, throttle, brake), clipped to range."""
    a = min(max(acceleration / MAX_ACCELERATION, -1.0), 1.0)
    s = min(max(steering / MAX_STEERING, -1.0), 1.0)
    return np.array([s, max(a, 0.0), max(-a, 0.0)], dtype=np.float32)
