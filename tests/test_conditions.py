from __future__ import annotations

import numpy as np
import pytest

from gfpas.driving.camera import EGO, MARKING, ROAD, TRAFFIC
from gfpas.driving.conditions import (
    CONDITIONS,
    SOURCE_CONDITIONS,
    TARGET_CONDITIONS,
    apply_condition,
)
from tests.driving_helpers import make_env, place


@pytest.fixture(scope="module")
def scene():
    """A clean highway frame with the ego, a car ahead and markings, and their pixel masks."""
    env = make_env()
    env.reset(seed=4)
    car = next(v for v in env.road.vehicles if v is not env.ego)
    s = env.ego.lane.local_coordinates(env.ego.position)[0]
    place(env, car, env.ego.lane_index, s + 8.0)
    frame = env.render_clean()
    spec = env.camera.spec
    rows, cols = np.mgrid[0 : spec.height, 0 : spec.width]
    near = np.hypot(cols - spec.ego_x, rows - spec.height / 2) < 15 * spec.pixels_per_meter
    masks = {
        name: np.all(frame == colour, axis=2) & near
        for name, colour in (("road", ROAD), ("ego", EGO), ("car", TRAFFIC))
    }
    # Markings are 1-pixel anti-aliased lines: their centres are the near-white pixels.
    masks["marking"] = np.all(frame >= MARKING[0] - 60, axis=2) & near
    for name, mask in masks.items():
        assert mask.sum() > 10, f"the scene has no {name} pixels near the ego"
    return frame, masks, spec


def test_source_and_target_sets_are_the_papers():
    assert SOURCE_CONDITIONS == (
        "sunny",
        "overcast_day",
        "overcast_night",
        "rain_day",
        "fog_day",
        "thunderstorm_day",
    )
    assert TARGET_CONDITIONS == ("rain_night", "thunderstorm_night", "snow_day")
    assert not set(SOURCE_CONDITIONS) & set(TARGET_CONDITIONS)


@pytest.mark.parametrize("condition", CONDITIONS)
def test_every_condition_changes_the_frame_and_none_is_black(scene, condition):
    frame, _, spec = scene
    seen = apply_condition(condition, frame, np.random.default_rng(0), spec)
    assert seen.shape == frame.shape and seen.dtype == np.uint8
    assert np.abs(seen.astype(int) - frame.astype(int)).mean() > 3
    assert seen.mean() > 20


@pytest.mark.parametrize("condition", CONDITIONS)
def test_markings_ego_and_traffic_stay_distinguishable_from_the_road(scene, condition):
    # Mean colour distance (RGB, 0-255) to the road near the ego; 15 is a clearly visible step.
    frame, masks, spec = scene
    seen = apply_condition(condition, frame, np.random.default_rng(1), spec).astype(float)
    road = seen[masks["road"]].mean(axis=0)
    for thing in ("marking", "ego", "car"):
        colour = seen[masks[thing]].mean(axis=0)
        assert np.linalg.norm(colour - road) > 15, thing
    # The ego and traffic stay told apart from each other too.
    assert np.linalg.norm(seen[masks["ego"]].mean(axis=0) - seen[masks["car"]].mean(axis=0)) > 15


def test_conditions_are_deterministic_for_a_generator_seed(scene):
    frame, _, spec = scene
    a = apply_condition("thunderstorm_night", frame, np.random.default_rng(7), spec)
    b = apply_condition("thunderstorm_night", frame, np.random.default_rng(7), spec)
    assert np.array_equal(a, b)


def test_unknown_condition_is_named_with_the_choices(scene):
    frame, _, spec = scene
    with pytest.raises(
        ValueError, match=r"condition='hail' is not allowed: choose one of \['sunny'"
    ):
        apply_condition("hail", frame, np.random.default_rng(0), spec)
