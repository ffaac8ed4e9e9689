"""Faster traffic for highway-env, with trajectories unchanged.

highway-env's traffic is all-pairs Python: every IDM/MOBIL vehicle scans every other vehicle
for its neighbours (`Road.neighbour_vehicles`) several times per substep, every vehicle finds
its closest lane by scanning every lane, and collisions are checked over all pairs. Here the
lane coordinates of all vehicles are computed once per substep and lane with numpy, and the
closest-lane and collision checks are vectorised.

Each fast path gives the stock answer exactly: where a vectorised value lies within `_EPS` of
a decision boundary (a tie between two candidates, a lane edge, a collision radius), the stock
scalar code decides instead. tests/test_fast_traffic.py compares whole trajectories.
"""

from __future__ import annotations

import bisect

import numpy as np
from highway_env import utils
from highway_env.road.lane import AbstractLane, CircularLane, SineLane, StraightLane
from highway_env.road.road import LaneIndex, Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Landmark

_EPS = 1e-6


def lane_coordinates(
    lane: AbstractLane, positions: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """(longitudinal, lateral) of many positions in one lane's frame; None for unsupported lanes."""
    kind = type(lane)
    if kind is StraightLane or kind is SineLane:
        delta = positions - lane.start
        s = delta[:, 0] * lane.direction[0] + delta[:, 1] * lane.direction[1]
        lat = delta[:, 0] * lane.direction_lateral[0] + delta[:, 1] * lane.direction_lateral[1]
        if kind is SineLane:
            lat = lat - lane.amplitude * np.sin(lane.pulsation * s + lane.phase)
        return s, lat
    if kind is CircularLane:
        delta = positions - lane.center
        phi = np.arctan2(delta[:, 1], delta[:, 0])
        phi = lane.start_phase + ((phi - lane.start_phase + np.pi) % (2 * np.pi) - np.pi)
        r = np.sqrt(delta[:, 0] ** 2 + delta[:, 1] ** 2)
        return lane.direction * (phi - lane.start_phase) * lane.radius, lane.direction * (
            lane.radius - r
        )
    return None


def _clip(x, low, high):
    """np.clip for one scalar, without numpy's per-call overhead (the same value, NaN too)."""
    return min(max(x, low), high)


class FastIDMVehicle(IDMVehicle):
    """highway-env's IDMVehicle with scalar clips instead of np.clip, and its closest-lane
    update batched by FastRoad.step; nothing else changed.

    `act`, `acceleration` and `steering_control` are highway-env 1.12's (MIT licence), line for
    line, but for np.clip → _clip: numpy's scalar clip costs microseconds a call, and traffic
    makes hundreds of them a step.
    """

    def on_state_update(self) -> None:
        # A vehicle's step reads only its own state, so its lane can be found after every
        # vehicle has stepped, for all of them in one vectorised search.
        pending = getattr(self.road, "pending_lane_updates", None)
        if pending is None:
            super().on_state_update()
        else:
            pending.append(self)

    def act(self, action: dict | str | None = None):
        if self.crashed:
            return
        action = {}
        self.follow_road()
        if self.enable_lane_change:
            self.change_lane_policy()
        action["steering"] = self.steering_control(self.target_lane_index)
        action["steering"] = _clip(
            action["steering"], -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE
        )
        front_vehicle, rear_vehicle = self.road.neighbour_vehicles(self, self.lane_index)
        action["acceleration"] = self.acceleration(
            ego_vehicle=self, front_vehicle=front_vehicle, rear_vehicle=rear_vehicle
        )
        if self.lane_index != self.target_lane_index:
            front_vehicle, rear_vehicle = self.road.neighbour_vehicles(self, self.target_lane_index)
            target_idm_acceleration = self.acceleration(
                ego_vehicle=self, front_vehicle=front_vehicle, rear_vehicle=rear_vehicle
            )
            action["acceleration"] = min(action["acceleration"], target_idm_acceleration)
        action["acceleration"] = _clip(action["acceleration"], -self.ACC_MAX, self.ACC_MAX)
        Vehicle.act(self, action)

    def acceleration(
        self,
        ego_vehicle: ControlledVehicle,
        front_vehicle: Vehicle = None,
        rear_vehicle: Vehicle = None,
    ) -> float:
        if not ego_vehicle or not isinstance(ego_vehicle, Vehicle):
            return 0
        ego_target_speed = getattr(ego_vehicle, "target_speed", 0)
        if ego_vehicle.lane and ego_vehicle.lane.speed_limit is not None:
            ego_target_speed = _clip(ego_target_speed, 0, ego_vehicle.lane.speed_limit)
        acceleration = self.COMFORT_ACC_MAX * (
            1
            - np.power(
                max(ego_vehicle.speed, 0) / abs(utils.not_zero(ego_target_speed)),
                self.DELTA,
            )
        )
        if front_vehicle:
            d = ego_vehicle.lane_distance_to(front_vehicle)
            acceleration -= self.COMFORT_ACC_MAX * np.power(
                self.desired_gap(ego_vehicle, front_vehicle) / utils.not_zero(d), 2
            )
        return acceleration

    def steering_control(self, target_lane_index: LaneIndex) -> float:
        target_lane = self.road.network.get_lane(target_lane_index)
        lane_coords = target_lane.local_coordinates(self.position)
        lane_next_coords = lane_coords[0] + self.speed * self.TAU_PURSUIT
        lane_future_heading = target_lane.heading_at(lane_next_coords)
        lateral_speed_command = -self.KP_LATERAL * lane_coords[1]
        heading_command = np.arcsin(
            _clip(lateral_speed_command / utils.not_zero(self.speed), -1, 1)
        )
        heading_ref = lane_future_heading + _clip(heading_command, -np.pi / 4, np.pi / 4)
        heading_rate_command = self.KP_HEADING * utils.wrap_to_pi(heading_ref - self.heading)
        slip_angle = np.arcsin(
            _clip(
                self.LENGTH / 2 / utils.not_zero(self.speed) * heading_rate_command,
                -1,
                1,
            )
        )
        steering_angle = np.arctan(2 * np.tan(slip_angle))
        steering_angle = _clip(steering_angle, -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE)
        return float(steering_angle)


class FastRoadNetwork(RoadNetwork):
    """A RoadNetwork whose closest-lane search is vectorised over its lanes."""

    @classmethod
    def wrap(cls, network: RoadNetwork) -> FastRoadNetwork:
        fast = cls.__new__(cls)
        fast.__dict__.update(network.__dict__)
        fast._table = None
        return fast

    def _lane_table(self) -> tuple[list[LaneIndex], list[AbstractLane], dict]:
        count = sum(len(lanes) for to in self.graph.values() for lanes in to.values())
        if self._table is not None and len(self._table[0]) == count:
            return self._table
        indexes, lanes = [], []
        for _from, to_dict in self.graph.items():
            for _to, lane_list in to_dict.items():
                for _id, lane in enumerate(lane_list):
                    indexes.append((_from, _to, _id))
                    lanes.append(lane)
        straight = [i for i, lane in enumerate(lanes) if type(lane) is StraightLane]
        circular = [i for i, lane in enumerate(lanes) if type(lane) is CircularLane]
        other = [i for i in range(len(lanes)) if i not in set(straight) | set(circular)]
        groups = {
            "straight": (
                np.array(straight, dtype=int),
                np.array([lanes[i].start for i in straight]).reshape(-1, 2),
                np.array([lanes[i].direction for i in straight]).reshape(-1, 2),
                np.array([lanes[i].direction_lateral for i in straight]).reshape(-1, 2),
                np.array([lanes[i].length for i in straight]),
                np.array([lanes[i].heading for i in straight]),
            ),
            "circular": (
                np.array(circular, dtype=int),
                np.array([lanes[i].center for i in circular]).reshape(-1, 2),
                np.array([lanes[i].radius for i in circular]),
                np.array([lanes[i].start_phase for i in circular]),
                np.array([lanes[i].direction for i in circular]),
                np.array([lanes[i].length for i in circular]),
            ),
            "other": np.array(other, dtype=int),
        }
        self._table = (indexes, lanes, groups)
        return self._table

    def get_closest_lane_index(
        self, position: np.ndarray, heading: float | None = None
    ) -> LaneIndex:
        if heading is None:
            return super().get_closest_lane_index(position, heading)
        return self.closest_lane_indexes(np.reshape(position, (1, 2)), np.array([heading]))[0]

    def closest_lane_indexes(self, positions: np.ndarray, headings: np.ndarray) -> list:
        """`get_closest_lane_index` for many (position, heading) pairs at once."""
        indexes, lanes, groups = self._lane_table()
        distances = np.empty((len(positions), len(lanes)))
        heading = headings[:, None]
        idx, start, direction, lateral_dir, length, lane_heading = groups["straight"]
        if idx.size:
            delta = positions[:, None, :] - start[None]
            s = delta[..., 0] * direction[:, 0] + delta[..., 1] * direction[:, 1]
            r = delta[..., 0] * lateral_dir[:, 0] + delta[..., 1] * lateral_dir[:, 1]
            angle = np.abs((heading - lane_heading + np.pi) % (2 * np.pi) - np.pi)
            distances[:, idx] = np.abs(r) + np.maximum(s - length, 0) + np.maximum(-s, 0) + angle
        idx, center, radius, start_phase, sign, length = groups["circular"]
        if idx.size:
            delta = positions[:, None, :] - center[None]
            phi = np.arctan2(delta[..., 1], delta[..., 0])
            phi = start_phase + ((phi - start_phase + np.pi) % (2 * np.pi) - np.pi)
            s = sign * (phi - start_phase) * radius
            r = sign * (radius - np.sqrt(delta[..., 0] ** 2 + delta[..., 1] ** 2))
            lane_heading = sign * s / radius + start_phase + np.pi / 2 * sign
            angle = np.abs((heading - lane_heading + np.pi) % (2 * np.pi) - np.pi)
            distances[:, idx] = np.abs(r) + np.maximum(s - length, 0) + np.maximum(-s, 0) + angle
        for i in groups["other"]:
            for p in range(len(positions)):
                distances[p, i] = lanes[i].distance_with_heading(positions[p], headings[p])
        best = distances.min(axis=1, keepdims=True)
        near = distances <= best + _EPS
        chosen = np.argmax(near, axis=1).tolist()
        # A near-tie (e.g. at the join of two lane segments) is decided by the stock code.
        for p in np.flatnonzero(near.sum(axis=1) > 1):
            candidates = np.flatnonzero(near[p])
            exact = [lanes[i].distance_with_heading(positions[p], headings[p]) for i in candidates]
            chosen[p] = int(candidates[int(np.argmin(exact))])
        return [indexes[i] for i in chosen]


class _MemoisedCoordinates:
    """A lane's `local_coordinates`, remembered per position until the road steps.

    IDM, MOBIL and the lane-following controller ask for the same (lane, position) pairs many
    times per substep; the answer is a pure function of both, so it is computed once.
    """

    def __init__(self, compute) -> None:
        self.compute = compute
        self.cache: dict[tuple[float, float], tuple[float, float]] = {}

    def __call__(self, position: np.ndarray) -> tuple[float, float]:
        key = (position[0], position[1])
        hit = self.cache.get(key)
        if hit is None:
            hit = self.cache[key] = self.compute(position)
        return hit


class FastRoad(Road):
    """A Road with vectorised neighbour search and collision pre-checks (same results)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.network = FastRoadNetwork.wrap(self.network)
        self._memos = []
        for to_dict in self.network.graph.values():
            for lanes in to_dict.values():
                for lane in lanes:
                    memo = _MemoisedCoordinates(lane.local_coordinates)
                    lane.local_coordinates = memo
                    self._memos.append(memo)
        # Keyed by id(lane): the coordinates of every road user in that lane, this substep.
        self._coordinates: dict[int, tuple[np.ndarray, np.ndarray] | None] = {}
        self.pending_lane_updates: list | None = None
        self._tables: dict[LaneIndex, tuple | None] = {}
        self._others: list | None = None

    def invalidate(self) -> None:
        """Forget cached coordinates: positions or the set of road users changed."""
        self._coordinates.clear()
        self._tables.clear()
        self._others = None
        for memo in self._memos:
            memo.cache.clear()

    def _road_users(self) -> tuple[list, np.ndarray]:
        if self._others is None:
            others = [o for o in self.vehicles + self.objects if not isinstance(o, Landmark)]
            positions = np.array([o.position for o in others], dtype=float).reshape(-1, 2)
            self._others = (others, positions)
        return self._others

    def step(self, dt: float) -> None:
        self.pending_lane_updates = []
        try:
            for vehicle in self.vehicles:
                vehicle.step(dt)
        finally:
            pending, self.pending_lane_updates = self.pending_lane_updates, None
        self._update_lanes(pending)
        self.invalidate()
        self._handle_collisions(dt)

    def _update_lanes(self, vehicles: list) -> None:
        """The rest of Vehicle.on_state_update, for the vehicles that deferred it."""
        if not vehicles:
            return
        positions = np.array([v.position for v in vehicles], dtype=float)
        headings = np.array([v.heading for v in vehicles], dtype=float)
        for vehicle, index in zip(
            vehicles, self.network.closest_lane_indexes(positions, headings), strict=True
        ):
            vehicle.lane_index = index
            vehicle.lane = self.network.get_lane(index)
            if self.record_history:
                vehicle.history.appendleft(vehicle.create_from(vehicle))

    def _handle_collisions(self, dt: float) -> None:
        vehicles = self.vehicles
        if not vehicles:
            return
        positions = np.array([v.position for v in vehicles], dtype=float)
        diagonal = np.array([v.diagonal for v in vehicles], dtype=float)
        speed = np.array([v.speed for v in vehicles], dtype=float)
        gaps = positions[None, :, :] - positions[:, None, :]
        distance = np.sqrt(gaps[..., 0] ** 2 + gaps[..., 1] ** 2)
        # _is_colliding's own early exit, with a margin: pairs near the radius go to stock code.
        reach = (diagonal[:, None] + diagonal[None, :]) / 2 + speed[:, None] * dt
        first, second = np.nonzero(np.triu(distance <= reach + _EPS, k=1))
        if first.size:
            keep = ~self._surely_apart(vehicles, first, second, gaps[first, second], dt)
            first, second = first[keep], second[keep]
        pairs: dict[int, list[int]] = {}
        for i, j in zip(first.tolist(), second.tolist(), strict=True):
            pairs.setdefault(i, []).append(j)
        for i, vehicle in enumerate(vehicles):
            for j in pairs.get(i, ()):
                vehicle.handle_collisions(vehicles[j], dt)
            for other in self.objects:
                vehicle.handle_collisions(other, dt)

    @staticmethod
    def _surely_apart(vehicles, first, second, gap, dt: float) -> np.ndarray:
        """Pairs that a separating axis (either car's heading or its normal) keeps apart by
        more than a margin, now and after both move by velocity·dt: stock code's polygon test
        finds no intersection for them, so it can be skipped."""
        heading = np.array([v.heading for v in vehicles])
        half_length = np.array([v.LENGTH / 2 for v in vehicles])
        half_width = np.array([v.WIDTH / 2 for v in vehicles])
        velocity = np.array([v.velocity for v in vehicles], dtype=float).reshape(-1, 2) * dt
        forward = np.stack([np.cos(heading), np.sin(heading)], axis=1)
        normal = np.stack([-forward[:, 1], forward[:, 0]], axis=1)
        axes = np.stack([forward[first], normal[first], forward[second], normal[second]], axis=1)

        def extent(index):
            along = np.abs(np.einsum("pk,pak->pa", forward[index], axes))
            across = np.abs(np.einsum("pk,pak->pa", normal[index], axes))
            return half_length[index, None] * along + half_width[index, None] * across

        separation = np.abs(np.einsum("pk,pak->pa", gap, axes))
        sweep = np.abs(np.einsum("pk,pak->pa", velocity[first], axes)) + np.abs(
            np.einsum("pk,pak->pa", velocity[second], axes)
        )
        clearance = separation - extent(first) - extent(second) - sweep
        return np.any(clearance > 0.05, axis=1)

    def _search_lanes(self, lane_index: LaneIndex, lane: AbstractLane) -> list:
        """The (lane, offset) pairs stock `neighbour_vehicles` searches, in its order."""
        lanes_offsets = [(lane, 0.0)]
        if self.neighbour_vehicles_connected_lanes:
            _from, _to, _id = lane_index
            for next_lanes in self.network.graph.get(_to, {}).values():
                if _id < len(next_lanes):
                    lanes_offsets.append((next_lanes[_id], lane.length))
                elif next_lanes:
                    lanes_offsets.append((next_lanes[0], lane.length))
            for to_dict in self.network.graph.values():
                if _from in to_dict:
                    prev_lanes = to_dict[_from]
                    if _id < len(prev_lanes):
                        prev_lane = prev_lanes[_id]
                    elif prev_lanes:
                        prev_lane = prev_lanes[0]
                    else:
                        continue
                    lanes_offsets.append((prev_lane, -prev_lane.length))
        return lanes_offsets

    def _lane_coordinates(self, lane: AbstractLane):
        key = id(lane)
        if key not in self._coordinates:
            _, positions = self._road_users()
            self._coordinates[key] = lane_coordinates(lane, positions)
        return self._coordinates[key]

    def _neighbour_table(self, lane_index: LaneIndex, lane: AbstractLane):
        """Road users matched to `lane_index`'s search lanes, sorted by their longitudinal
        position in its frame, with the users whose match is too close to call; None where a
        search lane's geometry is not vectorised."""
        if lane_index in self._tables:
            return self._tables[lane_index]
        others, _ = self._road_users()
        s_eff = np.zeros(len(others))
        matched = np.zeros(len(others), dtype=bool)
        ambiguous = np.zeros(len(others), dtype=bool)
        table = None
        for search_lane, offset in self._search_lanes(lane_index, lane):
            coordinates = self._lane_coordinates(search_lane)
            if coordinates is None or not isinstance(search_lane, StraightLane | CircularLane):
                break
            s_l, lat_l = coordinates
            half_width = search_lane.width_at(0) / 2 + 1
            lo = -AbstractLane.VEHICLE_LENGTH
            hi = search_lane.length + AbstractLane.VEHICLE_LENGTH
            undecided = ~matched & ~ambiguous
            ambiguous |= undecided & (
                (np.abs(np.abs(lat_l) - half_width) < _EPS)
                | (np.abs(s_l - lo) < _EPS)
                | (np.abs(s_l - hi) < _EPS)
            )
            on_lane = (np.abs(lat_l) <= half_width) & (s_l >= lo) & (s_l < hi) & undecided
            on_lane &= ~ambiguous
            s_eff[on_lane] = s_l[on_lane] + offset
            matched |= on_lane
        else:
            order = np.flatnonzero(matched)[np.argsort(s_eff[matched], kind="stable")]
            table = (
                s_eff[order].tolist(),
                [others[i] for i in order],
                {id(others[i]) for i in np.flatnonzero(ambiguous)},
            )
        self._tables[lane_index] = table
        return table

    def neighbour_vehicles(self, vehicle, lane_index: LaneIndex = None):
        lane_index = lane_index or vehicle.lane_index
        if not lane_index:
            return None, None
        lane = self.network.get_lane(lane_index)
        table = self._neighbour_table(lane_index, lane)
        if table is None or (table[2] and table[2] != {id(vehicle)}):
            return super().neighbour_vehicles(vehicle, lane_index)
        s_sorted, users, _ = table
        s = lane.local_coordinates(vehicle.position)[0]
        k = bisect.bisect_left(s_sorted, s)
        ahead = [j for j in range(k, min(k + 3, len(users))) if users[j] is not vehicle][:2]
        behind = [j for j in range(k - 1, max(k - 4, -1), -1) if users[j] is not vehicle][:2]
        # Stock code breaks ties by list order; any near-tie goes to it.
        close_to_s = any(abs(s_sorted[j[0]] - s) < _EPS for j in (ahead, behind) if j)
        tied = any(
            len(j) == 2 and abs(s_sorted[j[0]] - s_sorted[j[1]]) < _EPS for j in (ahead, behind)
        )
        if close_to_s or tied:
            return super().neighbour_vehicles(vehicle, lane_index)
        v_front = users[ahead[0]] if ahead else None
        v_rear = users[behind[0]] if behind else None
        return v_front, v_rear
