"""The frame's format: size, scales and cues of the ego camera (`camera.py` draws it).

A light module (numpy only), so a config's identity can cover the frame's format: frames of
another format are other demonstrations and train other policies.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class CameraSpec:
    height: int = 66
    width: int = 200
    # Sideways scale (rows); forward scale (columns).
    pixels_per_meter: float = 4.0
    forward_pixels_per_meter: float = 2.4
    ego_x: int = 24
    gauge_rows: int = 3
    gauge_max_speed: float = 40.0
    # Seconds of relative motion each car's streak shows (0: no streaks).
    trail_s: float = 1.0

    def metres(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel columns/rows → metres ahead of / to the right of the ego."""
        return (
            (u - self.ego_x) / self.forward_pixels_per_meter,
            (v - self.height / 2) / self.pixels_per_meter,
        )

    def column_of(self, ahead_m: float) -> int:
        """The pixel column `ahead_m` metres ahead of the ego."""
        return self.ego_x + round(ahead_m * self.forward_pixels_per_meter)

    @property
    def view_ahead_m(self) -> float:
        return (self.width - self.ego_x) / self.forward_pixels_per_meter


def frame_format() -> dict:
    """The default camera's settings, as part of what a dataset or a run's config computes."""
    return asdict(CameraSpec())
