"""Reward and safety counters on scripted crash, lane-departure and straddling episodes."""

from __future__ import annotations

import numpy as np
import pytest

from gfpas.driving.safety import (
    LanePosition,
    LaneRules,
    LaneViolationTracker,
    SafetyCounters,
    step_reward,
)
from tests.driving_helpers import clear_traffic, make_env, place

STRAIGHT = np.array([0.0, 0.0, 0.0])


def drive(env, action, steps):
    counters, rewards, infos = SafetyCounters(), [], []
    for _ in range(steps):
        _, reward, terminated, truncated, info = env.step(action)
        counters.record_step(info, env.dt)
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            counters.episodes += 1
            return counters, rewards, infos, terminated
    return counters, rewards, infos, False


def test_rear_ending_a_stopped_car_is_one_crash_and_ends_the_episode():
    env = make_env()
    env.reset(seed=5)
    clear_traffic(env, keep=1)
    ego, car = env.road.vehicles
    lane = ("0", "1", 1)
    place(env, ego, lane, 300.0, speed=20.0)
    place(env, car, lane, 315.0, speed=0.0)
    car.target_speed = 0.0
    counters, rewards, infos, terminated = drive(env, np.array([0.0, 1.0, 0.0]), 50)
    assert terminated and infos[-1]["collision"] and not infos[-1]["off_road"]
    assert counters.collisions == 1 and counters.crashes == 1 and counters.episodes == 1
    assert rewards[-1] == 1.0  # crashed (0) but inside its lane (1)
    assert all(r == 2.0 for r in rewards[:-1])
    assert len(rewards) < 10


def test_a_crash_off_the_road_is_one_crash_and_no_violation():
    env = make_env()
    env.reset(seed=6)
    clear_traffic(env)
    place(env, env.ego, ("0", "1", 0), 300.0, speed=15.0)  # the lane by the road's edge
    counters, rewards, infos, terminated = drive(env, np.array([-0.3, 0.0, 0.0]), 40)
    assert terminated and infos[-1]["off_road"] and not infos[-1]["collision"]
    # The edge was crossed (a violation began) before the car left the road...
    assert sum(info["lane_violation_started"] for info in infos) == 1
    assert sum(info["lane_violation"] for info in infos) > 1
    # ...but the exit is counted once, as a crash.
    assert infos[-1]["lane_violation_was_crash"]
    assert counters.lane_violations == 0
    assert counters.off_road == 1 and counters.crashes == 1
    assert rewards[0] == 2.0 and 0.0 in rewards  # off the road: no crash bonus, no lane bonus
    assert counters.distance_m == pytest.approx(sum(i["distance_m"] for i in infos))


def test_straddling_a_dashed_line_counts_after_max_straddle():
    env = make_env()
    env.reset(seed=7)
    clear_traffic(env)
    place(env, env.ego, ("0", "1", 1), 300.0, lateral=2.0, speed=10.0)  # on the 1|2 marking
    counters, rewards, infos, terminated = drive(env, STRAIGHT, 25)
    assert not terminated
    flags = [info["lane_violation"] for info in infos]
    # 3 s at 5 Hz: 15 steps straddling are allowed (a lane change), the 16th is a violation.
    assert flags[:15] == [False] * 15 and all(flags[15:])
    assert counters.lane_violations == 1
    assert not any(info["lane_violation_was_crash"] for info in infos)
    assert rewards[:15] == [2.0] * 15 and rewards[15:] == [1.0] * 10


def test_keeping_the_lane_earns_full_reward_and_counts_distance():
    env = make_env()
    env.reset(seed=8)
    clear_traffic(env)
    place(env, env.ego, ("0", "1", 2), 300.0, speed=20.0)
    counters, rewards, _, terminated = drive(env, STRAIGHT, 20)
    assert not terminated and rewards == [2.0] * 20
    assert counters.lane_violations == 0 and counters.crashes == 0
    assert counters.km == pytest.approx(20 * 0.2 * 20.0 / 1000, rel=1e-6)
    assert counters.per_km(counters.lane_violations) == 0.0


def test_violation_tracker_counts_onsets_only():
    tracker = LaneViolationTracker(LaneRules(max_straddle_s=0.5))
    inside = LanePosition(0.0, 4.0, crosses_solid=False, crosses_dashed=False, off_road=False)
    solid = LanePosition(2.5, 4.0, crosses_solid=True, crosses_dashed=False, off_road=False)
    events = [tracker.update(p, 0.2)[1] for p in (inside, solid, solid, inside, solid)]
    assert events == [False, True, False, False, True]


def test_step_reward_and_counter_round_trip():
    assert [
        step_reward(c, v) for c, v in ((False, False), (False, True), (True, False), (True, True))
    ] == [2, 1, 1, 0]
    counters = SafetyCounters(
        collisions=1,
        off_road=2,
        lane_violations=3,
        episodes=4,
        steps=50,
        distance_m=2500.0,
        driving_time_s=10.0,
    )
    data = counters.to_dict()
    assert data["crashes"] == 3 and data["lane_violations_per_km"] == pytest.approx(1.2)
    assert SafetyCounters.from_dict(data) == counters
    total = SafetyCounters()
    total.add(counters)
    total.add(counters)
    assert total.crashes == 6 and total.km == pytest.approx(5.0)
