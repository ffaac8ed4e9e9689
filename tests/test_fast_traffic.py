"""The vectorised traffic gives highway-env's trajectories exactly."""

from __future__ import annotations

import numpy as np
import pytest
from highway_env.road.road import Road

from gfpas.driving.fast_traffic import FastRoad
from tests.driving_helpers import make_env, place


def trajectory(road: str, fast: bool, seed: int, steps: int):
    env = make_env(road, fast_traffic=fast)
    env.reset(seed=seed)
    states = []
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.expert_action())
        states.append(
            np.array([[*v.position, v.heading, v.speed, v.crashed] for v in env.road.vehicles])
        )
        if terminated or truncated:
            break
    return states, env


@pytest.mark.parametrize("road", ["highway", "rural"])
@pytest.mark.parametrize("seed", [0, 1])
def test_fast_traffic_leaves_trajectories_unchanged(road, seed):
    fast, fast_env = trajectory(road, True, seed, 60)
    stock, stock_env = trajectory(road, False, seed, 60)
    assert isinstance(fast_env.road, FastRoad) and type(stock_env.road) is Road
    assert len(fast) == len(stock)
    for a, b in zip(fast, stock, strict=True):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("road", ["highway", "rural"])
def test_neighbours_and_closest_lanes_match_stock_for_every_vehicle_and_lane(road):
    _, env = trajectory(road, True, 3, 10)
    fast_road = env.road
    stock_road = Road(
        network=fast_road.network,
        vehicles=fast_road.vehicles,
        road_objects=fast_road.objects,
        neighbour_vehicles_connected_lanes=fast_road.neighbour_vehicles_connected_lanes,
    )
    graph = fast_road.network.graph
    lanes = [(f, t, i) for f in graph for t in graph[f] for i in range(len(graph[f][t]))]
    for vehicle in fast_road.vehicles:
        for lane in lanes:
            assert fast_road.neighbour_vehicles(vehicle, lane) == stock_road.neighbour_vehicles(
                vehicle, lane
            )
        closest = fast_road.network.get_closest_lane_index(vehicle.position, vehicle.heading)
        assert closest == type(fast_road.network).__mro__[1].get_closest_lane_index(
            fast_road.network, vehicle.position, vehicle.heading
        )


def test_collisions_in_a_crowded_scene_match_stock():
    # Cars packed a few metres apart across lanes, some overlapping: every collision branch
    # (the radius pre-check, the axis pre-check, the polygon test) is exercised.
    envs = [make_env("highway", fast_traffic=fast) for fast in (True, False)]
    rng = np.random.default_rng(0)
    layout = [
        (int(rng.integers(4)), rng.uniform(0, 40), rng.uniform(-1.5, 1.5), rng.uniform(0.3, 0.6))
        for _ in range(12)
    ]
    for env in envs:
        env.reset(seed=9)
        vehicles = env.road.vehicles[1:13]
        for vehicle, (lane, s, lateral, turn) in zip(vehicles, layout, strict=True):
            place(env, vehicle, ("0", "1", lane), 500.0 + s, lateral=lateral, speed=20.0)
            vehicle.heading += turn * (lateral / 1.5)
    for _ in range(5):
        states = []
        for env in envs:
            env.step(np.array([0.0, 0.5, 0.0]))
            states.append(
                np.array([[*v.position, v.heading, v.speed, v.crashed] for v in env.road.vehicles])
            )
        assert np.array_equal(*states)
    assert sum(v.crashed for v in envs[0].road.vehicles) >= 2
