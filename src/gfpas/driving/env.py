"""`gfpas/Drive-v0`: highway-env driving seen through the ego camera, with safety accounting.

Actions are (steering ∈ [-1, 1], throttle ∈ [0, 1], brake ∈ [0, 1]); observations are 66x200x3
uint8 ego-camera frames under the episode's visual condition. Each episode draws its road,
condition, start lane and start location from the domain with the episode's seed.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.envs.common.observation import ObservationType
from highway_env.envs.racetrack_env import RacetrackEnv
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle
from omegaconf import DictConfig, OmegaConf

from gfpas.driving.actions import MAX_ACCELERATION, MAX_STEERING, from_vehicle_command, to_command
from gfpas.driving.camera import CameraSpec, EgoCamera, draw_speed_gauge
from gfpas.driving.conditions import apply_condition
from gfpas.driving.domains import DomainConfig, RoadConfig
from gfpas.driving.fast_traffic import FastIDMVehicle, FastRoad
from gfpas.driving.safety import LaneRules, LaneViolationTracker, lane_position, step_reward

MAX_SPEED = 40.0


class EgoVehicle(IDMVehicle):
    """The ego: driven by the policy's commands, with IDM/MOBIL state kept for the expert."""

    def act(self, action: dict | None = None) -> None:
        # Road.act() calls act() on every vehicle with no action: the ego keeps its command.
        if action:
            Vehicle.act(self, action)

    def step(self, dt: float) -> None:
        super().step(dt)
        # highway-env's speed_range only corrects a negative speed on the next substep; braking
        # to a stop must not roll the car backwards even for one.
        self.speed = max(self.speed, 0.0)


class _NoObservation(ObservationType):
    """highway-env observes after every step; the camera replaces that work here."""

    def space(self) -> spaces.Space:
        return spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)

    def observe(self) -> np.ndarray:
        return np.zeros(1, dtype=np.float32)


class _Core(AbstractEnv):
    """highway-env's simulation of one road type (road, traffic, ego)."""

    def __init__(self, road: str, settings: RoadConfig, domain: DomainConfig) -> None:
        self.road_kind = road
        self.settings = settings
        self.fast = domain.fast_traffic
        super().__init__(
            {
                "action": {
                    "type": "ContinuousAction",
                    "acceleration_range": [-MAX_ACCELERATION, MAX_ACCELERATION],
                    "steering_range": [-MAX_STEERING, MAX_STEERING],
                    "speed_range": [0.0, MAX_SPEED],
                },
                "policy_frequency": domain.policy_frequency,
                "simulation_frequency": domain.simulation_frequency,
                # The rural loop is short segments: look for neighbours across their joins.
                "neighbour_vehicles_connected_lanes": road == "rural",
                "show_trajectories": False,
            }
        )

    def define_spaces(self) -> None:
        super().define_spaces()
        self.observation_type = _NoObservation(self)

    def _reset(self) -> None:
        if self.road_kind == "highway":
            network = RoadNetwork.straight_road_network(
                self.settings.lanes, length=10_000, speed_limit=self.settings.target_speed + 5
            )
            road_class = FastRoad if self.fast else Road
            self.road = road_class(network=network, np_random=self.np_random)
        else:
            RacetrackEnv._make_road(self)
            if self.fast:
                self.road = FastRoad(
                    network=self.road.network,
                    road_objects=self.road.objects,
                    np_random=self.np_random,
                )
        self.road.neighbour_vehicles_connected_lanes = self.config[
            "neighbour_vehicles_connected_lanes"
        ]
        self._place_vehicles()

    def _lanes(self) -> list:
        graph = self.road.network.graph
        return [(f, t, i) for f in graph for t in graph[f] for i in range(len(graph[f][t]))]

    def _place_vehicles(self) -> None:
        rng, road, cfg = self.np_random, self.road, self.settings
        lanes = self._lanes()
        ego_lane = lanes[rng.integers(len(lanes))]
        lane = road.network.get_lane(ego_lane)
        s0 = (
            rng.uniform(100.0, 2000.0)
            if self.road_kind == "highway"
            else rng.uniform(0.0, lane.length)
        )
        ego = EgoVehicle(
            road,
            lane.position(s0, 0.0),
            heading=lane.heading_at(s0),
            speed=cfg.target_speed * rng.uniform(0.7, 1.0),
            target_lane_index=ego_lane,
            target_speed=cfg.target_speed,
        )
        road.vehicles.append(ego)
        self.controlled_vehicles = [ego]
        for _ in range(cfg.vehicles):
            for _attempt in range(50):
                index, s = self._traffic_spot(lanes, s0)
                position = road.network.get_lane(index).position(s, 0.0)
                if all(self._free(v, index, position) for v in road.vehicles):
                    break
            else:
                continue  # the road is full: fewer vehicles than asked for
            traffic_class = FastIDMVehicle if self.fast else IDMVehicle
            vehicle = traffic_class.make_on_lane(road, index, s, speed=0.0)
            vehicle.speed = cfg.target_speed * rng.uniform(0.6, 0.9)
            vehicle.target_speed = cfg.target_speed * rng.uniform(0.8, 1.0)
            vehicle.randomize_behavior()
            road.vehicles.append(vehicle)
        if isinstance(road, FastRoad):
            road.invalidate()

    def _traffic_spot(self, lanes: list, s0: float) -> tuple:
        """A random lane and position for a traffic car: around the ego's start on the
        highway, anywhere on the rural loop."""
        rng, cfg = self.np_random, self.settings
        index = lanes[rng.integers(len(lanes))]
        if self.road_kind == "highway":
            window = max(cfg.vehicles * cfg.spacing_m / max(cfg.lanes, 1), 50.0)
            return index, s0 + rng.uniform(-0.3, 1.0) * window
        return index, rng.uniform(0.0, self.road.network.get_lane(index).length)

    def _free(self, vehicle, lane_index, position: np.ndarray) -> bool:
        # Room for IDM to settle: a long gap in the same lane, a car's length elsewhere.
        gap = 30.0 if vehicle.lane_index == lane_index else 8.0
        return bool(np.linalg.norm(vehicle.position - position) > gap)

    def _reward(self, action) -> float:  # the wrapper computes the paper's reward
        return 0.0

    def _is_terminated(self) -> bool:
        return False

    def _is_truncated(self) -> bool:
        return False


def as_domain(domain: DomainConfig | DictConfig | dict | None) -> DomainConfig:
    if domain is None:
        return DomainConfig()
    if isinstance(domain, DomainConfig):
        return domain
    if isinstance(domain, DictConfig):
        domain = OmegaConf.to_container(domain, resolve=True)
    settings = {k: RoadConfig(**v) for k, v in domain.get("road_settings", {}).items()}
    return DomainConfig(**{**domain, **({"road_settings": settings} if settings else {})})


class DriveEnv(gym.Env):
    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        domain: DomainConfig | DictConfig | dict | None = None,
        camera: CameraSpec | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.domain = as_domain(domain)
        self.camera = EgoCamera(camera)
        self.render_mode = render_mode
        spec = self.camera.spec
        self.observation_space = spaces.Box(0, 255, (spec.height, spec.width, 3), dtype=np.uint8)
        self.action_space = spaces.Box(
            np.array([-1.0, 0.0, 0.0], np.float32), np.array([1.0, 1.0, 1.0], np.float32)
        )
        self.dt = 1.0 / self.domain.policy_frequency
        self.max_steps = round(self.domain.episode_s * self.domain.policy_frequency)
        self._cores: dict[str, _Core] = {}
        self._core: _Core | None = None
        self._frame: np.ndarray | None = None

    @property
    def ego(self) -> Vehicle:
        return self._core.vehicle

    @property
    def road(self) -> Road:
        return self._core.road

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        self.road_kind = self.domain.roads[rng.integers(len(self.domain.roads))]
        self.condition = self.domain.conditions[rng.integers(len(self.domain.conditions))]
        if self.road_kind not in self._cores:
            self._cores[self.road_kind] = _Core(
                self.road_kind, self.domain.road_settings[self.road_kind], self.domain
            )
        self._core = self._cores[self.road_kind]
        self._core.reset(seed=int(rng.integers(2**31 - 1)))
        settings = self.domain.road_settings[self.road_kind]
        self._rules = LaneRules(
            marking_tolerance_m=settings.marking_tolerance_m,
            max_straddle_s=self.domain.max_straddle_s,
            off_road_margin_m=self.domain.off_road_margin_m,
        )
        self._tracker = LaneViolationTracker(self._rules)
        self._steps = 0
        observation = self._observe()
        return observation, {
            "road": self.road_kind,
            "condition": self.condition,
            **self._lane_info(),
        }

    def _observe(self) -> np.ndarray:
        scene = self.camera.render(self._core.road, self._core.vehicle)
        frame = apply_condition(self.condition, scene, self.np_random, self.camera.spec)
        self._frame = self.with_gauge(frame)
        return self._frame

    def with_gauge(self, frame: np.ndarray) -> np.ndarray:
        """`frame` with the ego's speed gauge drawn in (the dashboard is not weathered)."""
        return draw_speed_gauge(frame, float(self._core.vehicle.speed), self.camera.spec)

    def render_clean(self) -> np.ndarray:
        """The current frame without the visual condition (and without the gauge)."""
        return self.camera.render(self._core.road, self._core.vehicle)

    def _lane_info(self) -> dict[str, float]:
        ego = self._core.vehicle
        _, r = ego.lane.local_coordinates(ego.position)
        return {"lateral_offset": float(r), "speed": float(ego.speed)}

    def step(self, action: np.ndarray):
        if self._core is None:
            raise RuntimeError("call reset() before step()")
        core = self._core
        core.time += self.dt
        core._simulate(to_command(action))
        ego = core.vehicle
        position = lane_position(ego, self._rules)
        collision = bool(ego.crashed)
        off_road = position.off_road and not collision
        in_violation, violation_started = self._tracker.update(position, self.dt)
        crashed = collision or off_road
        # Leaving the road crosses its edge first: that violation is the crash itself, and is
        # counted once, as a crash (the counters take back its onset).
        violation_was_crash = off_road and in_violation
        self._steps += 1
        terminated = crashed
        truncated = not terminated and self._steps >= self.max_steps
        info: dict[str, Any] = {
            "road": self.road_kind,
            "condition": self.condition,
            "collision": collision,
            "off_road": off_road,
            "lane_violation": in_violation,
            "lane_violation_started": violation_started,
            "lane_violation_was_crash": violation_was_crash,
            "distance_m": float(max(ego.speed, 0.0)) * self.dt,
            "lane_width": position.lane_width_m,
            **self._lane_info(),
        }
        reward = step_reward(crashed, in_violation)
        return self._observe(), reward, terminated, truncated, info

    def expert_action(self) -> np.ndarray:
        """The scripted expert: highway-env's own IDM + MOBIL + lane following, as an action.

        One addition: IDM also keeps its gap to a car ahead that is changing into the ego's
        lane (a cut-in), which stock IDM only notices once the car is in the lane.
        """
        ego = self._core.vehicle
        IDMVehicle.act(ego)
        acceleration = ego.action["acceleration"]
        for other in self._core.road.vehicles:
            if other is ego or getattr(other, "target_lane_index", None) != ego.lane_index:
                continue
            if other.lane_index != ego.lane_index and 0 < ego.lane_distance_to(other) < 40:
                acceleration = min(acceleration, ego.acceleration(ego, front_vehicle=other))
        acceleration = max(acceleration, -ego.ACC_MAX)
        return from_vehicle_command(acceleration, ego.action["steering"])

    def render(self) -> np.ndarray | None:
        return self._frame
