"""The scripted scene of Table 5: a stalled car ahead, where the expert brakes."""

from __future__ import annotations

import pytest

from gfpas.driving.actions import LABELS
from gfpas.driving.env import as_domain
from gfpas.driving.scenes import stalled_car_env, stalled_car_frame


@pytest.mark.parametrize("gap_m", [8.0, 18.0, 50.0])
def test_the_stalled_car_is_ahead_in_the_egos_lane_and_the_expert_brakes_for_it(gap_m):
    env = stalled_car_env(as_domain(None), "rain_night", gap_m)
    ego, stalled = env.ego, env.road.vehicles[1]
    assert stalled.lane_index == ego.lane_index
    s_ego, _ = ego.lane.local_coordinates(ego.position)
    s_car, _ = ego.lane.local_coordinates(stalled.position)
    assert s_car - s_ego == pytest.approx(gap_m)
    assert (ego.speed, stalled.speed) == (25.0, 0.0)
    action = dict(zip(LABELS, env.expert_action(), strict=True))
    assert action["brake"] == pytest.approx(1.0) and action["throttle"] == 0.0


def test_the_scenes_frame_is_its_envs_observation():
    domain = as_domain(None)
    frame = stalled_car_frame(domain, "sunny", 30.0)
    assert (frame == stalled_car_env(domain, "sunny", 30.0)._observe()).all()
    assert (frame != stalled_car_frame(domain, "sunny", 50.0)).any()
