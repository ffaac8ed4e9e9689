"""Step reward and safety accounting (paper Sec. 3.3): crashes, lane violations, distance.

A lane violation is the car body crossing a marking it may not cross: a continuous line or
the road's edge at once, or a dashed line between two lanes when it straddles it for longer
than `max_straddle_s` (a lane change crosses one in about a second). It counts as one event
when it starts. Leaving the road (the car's centre more than `off_road_margin_m` past the
edge) ends the episode and counts as one crash; the edge crossing that led there is not also
counted as a lane violation.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from highway_env.road.lane import LineType

_SOLID = (LineType.CONTINUOUS, LineType.CONTINUOUS_LINE)


@dataclass
class LaneRules:
    # How far (m) the body may poke past a marking before it counts as crossing it.
    marking_tolerance_m: float = 0.2
    max_straddle_s: float = 3.0
    off_road_margin_m: float = 2.0


@dataclass(frozen=True)
class LanePosition:
    lateral_offset_m: float
    lane_width_m: float
    crosses_solid: bool
    crosses_dashed: bool
    off_road: bool


def lane_position(vehicle, rules: LaneRules) -> LanePosition:
    """Where the body of `vehicle` sits in its closest lane."""
    lane_index = vehicle.lane_index
    lane = vehicle.lane
    s, r = lane.local_coordinates(vehicle.position)
    width = lane.width_at(s)
    yaw = vehicle.heading - lane.heading_at(s)
    half_extent = vehicle.LENGTH / 2 * abs(math.sin(yaw)) + vehicle.WIDTH / 2 * abs(math.cos(yaw))
    limit = width / 2 + rules.marking_tolerance_m
    crosses = {0: r - half_extent < -limit, 1: r + half_extent > limit}
    solid = dashed = False
    for side, crossing in crosses.items():
        if not crossing:
            continue
        if _crossable(vehicle.road.network, lane_index, lane, side):
            dashed = True
        else:
            solid = True
    off_road = abs(r) > width / 2 + rules.off_road_margin_m and not _has_neighbour(
        vehicle.road.network, lane_index, 0 if r < 0 else 1
    )
    return LanePosition(float(r), float(width), solid, dashed, off_road)


def _neighbour_index(network, lane_index, side: int):
    _from, _to, _id = lane_index
    neighbour = _id - 1 if side == 0 else _id + 1
    lanes = network.graph.get(_from, {}).get(_to, [])
    return (_from, _to, neighbour) if 0 <= neighbour < len(lanes) else None


def _has_neighbour(network, lane_index, side: int) -> bool:
    return _neighbour_index(network, lane_index, side) is not None


def _crossable(network, lane_index, lane, side: int) -> bool:
    neighbour = _neighbour_index(network, lane_index, side)
    if neighbour is None:
        return False
    other = network.get_lane(neighbour)
    return lane.line_types[side] not in _SOLID and other.line_types[1 - side] not in _SOLID


class LaneViolationTracker:
    """Turns per-step lane positions into violation states and onset events."""

    def __init__(self, rules: LaneRules) -> None:
        self.rules = rules
        self.straddle_s = 0.0
        self.violating = False

    def update(self, position: LanePosition, dt: float) -> tuple[bool, bool]:
        """(in violation now, a new violation event started this step)."""
        self.straddle_s = self.straddle_s + dt if position.crosses_dashed else 0.0
        # The tolerance keeps summed float step lengths (0.2 · 15 = 3.0000000000000004) exact.
        straddled_too_long = self.straddle_s > self.rules.max_straddle_s + 1e-9
        violating = position.crosses_solid or straddled_too_long
        started = violating and not self.violating
        self.violating = violating
        return violating, started


def step_reward(crashed: bool, in_violation: bool) -> float:
    """+1 for no crash and +1 for staying inside the lane; 0 for each violated (max 2)."""
    return float(not crashed) + float(not in_violation)


@dataclass
class SafetyCounters:
    """Counters over a whole learning run: every episode of every rollout counts."""

    collisions: int = 0
    off_road: int = 0
    lane_violations: int = 0
    episodes: int = 0
    steps: int = 0
    distance_m: float = 0.0
    driving_time_s: float = 0.0

    @property
    def crashes(self) -> int:
        return self.collisions + self.off_road

    @property
    def km(self) -> float:
        return self.distance_m / 1000.0

    def per_km(self, count: int) -> float:
        return count / self.km if self.km > 0 else float("nan")

    def record_step(self, info: dict, dt: float) -> None:
        """Count one env step from DriveEnv's step info."""
        self.steps += 1
        self.distance_m += info["distance_m"]
        self.driving_time_s += dt
        self.collisions += int(info["collision"])
        self.off_road += int(info["off_road"])
        # An off-road exit's edge crossing is the crash, not also a lane violation.
        self.lane_violations += int(info["lane_violation_started"]) - int(
            info["lane_violation_was_crash"]
        )

    def add(self, other: SafetyCounters) -> None:
        for key, value in asdict(other).items():
            setattr(self, key, getattr(self, key) + value)

    def to_dict(self) -> dict[str, float]:
        return {
            **asdict(self),
            "crashes": self.crashes,
            "crashes_per_km": self.per_km(self.crashes),
            "lane_violations_per_km": self.per_km(self.lane_violations),
        }

    @classmethod
    def from_dict(cls, data: dict) -> SafetyCounters:
        return cls(**{k: data[k] for k in asdict(cls())})
