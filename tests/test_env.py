from __future__ import annotations

import re

import numpy as np
import pytest

from gfpas.driving.actions import from_vehicle_command, to_command
from gfpas.driving.conditions import SOURCE_CONDITIONS, TARGET_CONDITIONS
from gfpas.driving.domains import DomainConfig
from gfpas.driving.env import DriveEnv
from tests.driving_helpers import make_env


def rollout(env, seed, steps=30):
    observation, info = env.reset(seed=seed)
    frames, infos = [observation], [info]
    rng = np.random.default_rng(0)
    for _ in range(steps):
        action = np.array([rng.uniform(-0.2, 0.2), rng.uniform(0, 1), rng.uniform(0, 0.3)])
        observation, _, terminated, truncated, info = env.step(action)
        frames.append(observation)
        infos.append(info)
        if terminated or truncated:
            break
    return frames, infos


def test_an_episode_is_deterministic_for_its_seed():
    a_frames, a_infos = rollout(DriveEnv(), seed=11)
    b_frames, b_infos = rollout(DriveEnv(), seed=11)
    assert len(a_frames) == len(b_frames)
    assert all(np.array_equal(a, b) for a, b in zip(a_frames, b_frames, strict=True))
    assert a_infos == b_infos
    c_frames, _ = rollout(DriveEnv(), seed=12)
    assert not np.array_equal(a_frames[0], c_frames[0])


def test_each_episode_draws_road_condition_and_start_from_its_domain():
    env = DriveEnv(DomainConfig(conditions=list(TARGET_CONDITIONS)))
    draws = [env.reset(seed=s)[1] for s in range(40)]
    assert {d["road"] for d in draws} == {"highway", "rural"}
    assert {d["condition"] for d in draws} == set(TARGET_CONDITIONS)
    starts = set()
    for seed in range(10):
        env.reset(seed=seed)
        starts.add((env.road_kind, env.ego.lane_index, round(float(env.ego.position[0]), 1)))
    assert len(starts) == 10  # a random location and lane each episode


def test_source_domain_never_draws_a_target_condition():
    env = DriveEnv()
    assert {env.reset(seed=s)[1]["condition"] for s in range(60)} <= set(SOURCE_CONDITIONS)


def test_full_brake_stops_without_rolling_backwards():
    env = make_env()
    env.reset(seed=3)
    speeds = []
    for _ in range(40):
        *_, info = env.step(np.array([0.0, 0.0, 1.0]))
        speeds.append(info["speed"])
    assert min(speeds) >= 0.0 and speeds[-1] == 0.0


def test_episode_is_truncated_at_its_time_limit():
    env = DriveEnv(DomainConfig(roads=["highway"], episode_s=2.0))
    env.reset(seed=0)
    ends = [env.step(env.expert_action())[2:4] for _ in range(10)]
    assert ends.index((False, True)) == 9  # 2 s at 5 Hz


def test_actions_map_onto_highway_env_commands_and_back():
    np.testing.assert_allclose(to_command([0.5, 0.8, 0.2]), [0.6, 0.5])
    np.testing.assert_allclose(to_command([3.0, 2.0, -1.0]), [1.0, 1.0])
    np.testing.assert_allclose(from_vehicle_command(-2.5, np.pi / 8), [0.5, 0.0, 0.5])
    np.testing.assert_allclose(from_vehicle_command(10.0, -np.pi), [-1.0, 1.0, 0.0])


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"roads": ["city"]}, "domain.roads=['city'] is not allowed"),
        ({"conditions": ["hail"]}, "domain.conditions=['hail'] is not allowed"),
        ({"policy_frequency": 1}, "domain.policy_frequency=1 is not allowed"),
        ({"simulation_frequency": 16}, "domain.simulation_frequency=16 is not allowed"),
    ],
)
def test_bad_domains_are_refused_naming_the_key(override, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        DomainConfig(**override)
