"""Domains: which roads, traffic and visual conditions an episode draws from.

Also the schema of the `domain/` config group. `source` and `target` differ as the paper's
did: the weather and lighting of the camera frames (and, configurably, roads and traffic).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from gfpas.driving.conditions import CONDITIONS, SOURCE_CONDITIONS

ROADS = ("highway", "rural")


@dataclass
class RoadConfig:
    """One road type: its traffic and its lane-violation threshold."""

    vehicles: int = 20
    # Mean gap (m) between traffic vehicles in a lane around the ego's start.
    spacing_m: float = 30.0
    target_speed: float = 25.0
    # How far (m) the body may poke past a marking before it counts as a violation.
    marking_tolerance_m: float = 0.2
    lanes: int = 4


# What each number may be, and its test. Floats must be finite: a bare comparison lets nan
# through, and an infinite episode never ends.
_POSITIVE = ("a finite number > 0", lambda v: math.isfinite(v) and v > 0)
_NON_NEGATIVE = ("a finite number >= 0", lambda v: math.isfinite(v) and v >= 0)
_ROAD_RANGES: dict[str, tuple[str, Callable[[float], bool]]] = {
    # 0 vehicles is an empty road; a 0-lane highway has no lane to start in.
    "vehicles": ("an integer >= 0", lambda v: v >= 0),
    "spacing_m": _POSITIVE,
    "target_speed": _POSITIVE,
    "marking_tolerance_m": _NON_NEGATIVE,
    "lanes": ("an integer >= 1", lambda v: v >= 1),
}
_DOMAIN_RANGES: dict[str, tuple[str, Callable[[float], bool]]] = {
    "episode_s": _POSITIVE,
    "max_straddle_s": _POSITIVE,
    "off_road_margin_m": _NON_NEGATIVE,
}


def _default_roads() -> dict[str, RoadConfig]:
    return {
        "highway": RoadConfig(vehicles=20, spacing_m=30.0, target_speed=25.0, lanes=4),
        "rural": RoadConfig(vehicles=6, spacing_m=40.0, target_speed=10.0, lanes=2),
    }


@dataclass
class DomainConfig:
    name: str = "source"
    roads: list[str] = field(default_factory=lambda: list(ROADS))
    conditions: list[str] = field(default_factory=lambda: list(SOURCE_CONDITIONS))
    road_settings: dict[str, RoadConfig] = field(default_factory=_default_roads)
    episode_s: float = 40.0
    policy_frequency: int = 5
    simulation_frequency: int = 15
    max_straddle_s: float = 3.0
    off_road_margin_m: float = 2.0
    # Vectorised traffic (same trajectories as stock highway-env; see fast_traffic.py).
    fast_traffic: bool = True

    def __post_init__(self) -> None:
        def fail(key, value, allowed):
            raise ValueError(f"domain.{key}={value!r} is not allowed: {key} must be {allowed}")

        if not self.roads or any(r not in ROADS for r in self.roads):
            fail("roads", list(self.roads), f"a non-empty list drawn from {list(ROADS)}")
        if not self.conditions or any(c not in CONDITIONS for c in self.conditions):
            fail(
                "conditions",
                list(self.conditions),
                f"a non-empty list drawn from {list(CONDITIONS)}",
            )
        for road in self.roads:
            if road not in self.road_settings:
                fail(
                    "road_settings",
                    sorted(self.road_settings),
                    f"a mapping with a key for {road!r}",
                )
        if self.policy_frequency < 5:
            fail(
                "policy_frequency",
                self.policy_frequency,
                ">= 5 (at 1 Hz lane following leaves the road)",
            )
        # 0 is a multiple too, but simulates nothing.
        if self.simulation_frequency < 1 or self.simulation_frequency % self.policy_frequency:
            fail(
                "simulation_frequency",
                self.simulation_frequency,
                "a positive multiple of policy_frequency",
            )
        for key, (allowed, ok) in _DOMAIN_RANGES.items():
            if not ok(getattr(self, key)):
                fail(key, getattr(self, key), allowed)
        # Checked here, not in RoadConfig: only the domain knows which road a setting is for.
        for road, settings in self.road_settings.items():
            for key, (allowed, ok) in _ROAD_RANGES.items():
                if not ok(getattr(settings, key)):
                    fail(f"road_settings.{road}.{key}", getattr(settings, key), allowed)
