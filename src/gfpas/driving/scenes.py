"""Scripted scenes: the ego and traffic put exactly where a test or a table needs them."""

from __future__ import annotations

import numpy as np

from gfpas.driving.domains import DomainConfig
from gfpas.driving.env import DriveEnv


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


def stalled_car_env(
    domain: DomainConfig, condition: str, gap_m: float = 18.0, seed: int = 0
) -> DriveEnv:
    """The ego at highway speed with a stopped car `gap_m` ahead in its lane, under
    `condition`: a scene where braking is right (the paper's Table 5 used a pedestrian
    crossing on a green light)."""
    env = DriveEnv(
        DomainConfig(**{**vars(domain), "roads": ["highway"], "conditions": [condition]})
    )
    env.reset(seed=seed)
    clear_traffic(env, keep=1)
    ego = env.ego
    s, _ = ego.lane.local_coordinates(ego.position)
    place(env, ego, ego.lane_index, s, speed=25.0)
    stalled = env.road.vehicles[1]
    place(env, stalled, ego.lane_index, s + gap_m, speed=0.0)
    stalled.target_speed = 0.0
    return env


def stalled_car_frame(
    domain: DomainConfig, condition: str, gap_m: float = 18.0, seed: int = 0
) -> np.ndarray:
    """The ego camera's frame of :func:`stalled_car_env`'s scene."""
    return stalled_car_env(domain, condition, gap_m, seed)._observe()
