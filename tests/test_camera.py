from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import gfpas.driving  # noqa: F401  (registers gfpas/Drive-v0)
from gfpas.driving.camera import EGO, GAUGE, TRAFFIC, TRAIL
from gfpas.driving.env import MAX_SPEED
from tests.driving_helpers import clear_traffic, make_env, place


def test_registered_env_gives_paper_sized_uint8_frames():
    env = gym.make("gfpas/Drive-v0")
    observation, info = env.reset(seed=0)
    assert observation.shape == (66, 200, 3) and observation.dtype == np.uint8
    assert env.observation_space.contains(observation)
    assert info["road"] in ("highway", "rural")
    observation, *_ = env.step(env.action_space.sample())
    assert observation.shape == (66, 200, 3)


@pytest.mark.parametrize("heading", [0.0, 0.4, -0.7, 2.0])
def test_the_view_turns_with_the_heading(heading):
    env = make_env()
    env.reset(seed=1)
    clear_traffic(env, keep=1)
    ego, car = env.road.vehicles
    ego.heading = heading
    forward = np.array([np.cos(heading), np.sin(heading)])
    car.heading = heading
    car.position = ego.position + 15.0 * forward  # 15 m straight ahead of the ego
    frame = env.render_clean()
    spec = env.camera.spec
    ahead_px = spec.column_of(15.0)
    # Forward is to the right of the frame whatever the heading: the car sits there...
    assert tuple(frame[spec.height // 2, ahead_px]) == TRAFFIC
    assert tuple(frame[spec.height // 2, spec.ego_x]) == EGO
    # ...and not where a world-aligned view would have put it.
    if abs(heading) > 0.3:
        world_u = spec.column_of(15.0 * np.cos(heading))
        world_v = spec.height // 2 + round(15.0 * np.sin(heading) * spec.pixels_per_meter)
        if 0 <= world_u < spec.width and 0 <= world_v < spec.height:
            assert tuple(frame[world_v, world_u]) != TRAFFIC


def test_markings_are_drawn_on_both_roads():
    for road in ("highway", "rural"):
        env = make_env(road)
        env.reset(seed=2)
        frame = env.render_clean()
        white = np.all(frame > 200, axis=2)
        assert white.sum() > 50, road


def test_crashed_cars_turn_red():
    env = make_env()
    env.reset(seed=3)
    clear_traffic(env, keep=1)
    car = env.road.vehicles[1]
    place(env, car, env.ego.lane_index, env.ego.lane.local_coordinates(env.ego.position)[0] + 10)
    car.crashed = True
    frame = env.render_clean()
    spec = env.camera.spec
    assert tuple(frame[spec.height // 2, spec.column_of(10.0)]) == (220, 40, 40)


def test_the_view_reaches_past_the_experts_following_gap_at_top_speed():
    env = make_env()
    env.reset(seed=4)
    clear_traffic(env, keep=1)
    ego, car = env.road.vehicles
    # IDM's desired centre-to-centre gap s0 + v·T at the 40 m/s top speed (highway-env's IDM
    # constants; its DISTANCE_WANTED includes a car's length).
    gap = ego.DISTANCE_WANTED + ego.TIME_WANTED * MAX_SPEED
    s, _ = ego.lane.local_coordinates(ego.position)
    place(env, car, ego.lane_index, s + gap)
    spec = env.camera.spec
    assert spec.view_ahead_m > gap + ego.LENGTH / 2  # the whole car is in view
    frame = env.render_clean()
    row = frame[spec.height // 2]
    blue = np.flatnonzero(np.all(row == TRAFFIC, axis=1))
    assert blue.size and abs(blue.mean() - spec.column_of(gap)) <= 2


def test_the_speed_gauge_grows_with_speed_and_survives_the_weather():
    spec = make_env().camera.spec
    lit = []
    for speed in (0.0, 10.0, 25.0, 40.0):
        env = make_env(condition="thunderstorm_night")
        env.reset(seed=9)
        env.ego.speed = speed
        gauge = env._observe()[spec.height - spec.gauge_rows :]
        lit.append(int(np.all(gauge == GAUGE, axis=2)[0].sum()))
    assert lit == sorted(lit) and len(set(lit)) == 4
    assert lit[0] == 0 and lit[-1] == spec.width
    assert lit[2] == round(spec.width * 25.0 / spec.gauge_max_speed)


@pytest.mark.parametrize("car_speed", [15.0, 25.0, 32.0])
def test_a_cars_streak_shows_how_fast_the_ego_closes_on_it(car_speed):
    env = make_env()
    env.reset(seed=5)
    clear_traffic(env, keep=1)
    ego, car = env.road.vehicles
    s, _ = ego.lane.local_coordinates(ego.position)
    place(env, car, ego.lane_index, s + 30.0)
    ego.speed, car.speed = 25.0, car_speed
    car.heading = ego.heading
    spec = env.camera.spec
    row = env.render_clean()[spec.height // 2]
    streak = np.flatnonzero(np.all(row == TRAIL, axis=1))
    body = np.flatnonzero(np.all(row == TRAFFIC, axis=1))
    closing = 25.0 - car_speed
    if closing == 0:
        assert streak.size == 0  # equal speeds: nothing moves relative to the ego
        return
    # The streak is the body swept to where it will be `trail_s` on, relative to the ego.
    expected = abs(closing) * spec.trail_s * spec.forward_pixels_per_meter
    assert abs(streak.size - expected) <= 2
    if closing > 0:  # closing in: the streak points back at the ego
        assert streak.max() < body.min()
    else:
        assert streak.min() > body.max()
