"""Domains: which roads, traffic and visual conditions an episode draws from.

Also the schema of the `domain/` config group. `source` and `target` differ as the paper's
did: the weather and lighting of the camera frames (and, configurably, roads and traffic).
"""

from __future__ import annotations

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
        if self.simulation_frequency % self.policy_frequency:
            fail(
                "simulation_frequency", self.simulation_frequency, "a multiple of policy_frequency"
            )
        if self.episode_s <= 0:
            fail("episode_s", self.episode_s, "> 0")
