"""Scripted scenes for driving tests: put the ego and traffic exactly where a test needs them."""

from __future__ import annotations

import numpy as np

from gfpas.driving.domains import DomainConfig
from gfpas.driving.env import DriveEnv


def make_env(road: str = "highway", condition: str = "sunny", **domain) -> DriveEnv:
    return DriveEnv(DomainConfig(roads=[road], conditions=[condition], **domain))


def place(env: DriveEnv, vehicle, lane_index, s: float, lateral: float = 0.0, speed=None):
    """Move `vehicle` to (s, lateral) of a lane, heading along it."""
    lane = env.road.network.get_lane(lane_index)
    vehicle.position = np.array(lane.position(s, lateral), dtype=float)
    vehicle.heading = lane.heading_at(s)
    if speed is not None:
        vehicle.speed = speed
    vehicle.on_state_update()
    if hasattr(env.road, "invalidate"):
        env.road.invalidate()


def clear_traffic(env: DriveEnv, keep: int = 0) -> None:
    """Remove all traffic but the first `keep` cars (parked far away for later use)."""
    others = [v for v in env.road.vehicles if v is not env.ego]
    env.road.vehicles[:] = [env.ego, *others[:keep]]
    if hasattr(env.road, "invalidate"):
        env.road.invalidate()
