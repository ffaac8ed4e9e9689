"""An ego-centric RGB camera: a 66x200 top-down view that turns with the ego's heading, and a
speed gauge along its bottom edge.

Forward points to the right of the frame, the ego sits `ego_x` pixels from the left edge.
The scale is anisotropic: 2.4 px/m forward, so the view reaches 73 m ahead (beyond IDM's
desired gap of 70 m at the 40 m/s top speed, 47.5 m at the 25 m/s source traffic speed) and
10 m behind; 4 px/m sideways, so lanes keep their width on screen. The expert's throttle,
brake and steering gains all depend on speed, so the frame carries it: a dashboard bar in the
bottom `gauge_rows` rows whose length is speed / `gauge_max_speed` of the width (drawn after
the weather, as a lit dashboard would be). IDM brakes for the car ahead by the gap and by how
fast it closes (its desired gap grows by v·Δv / 2√(ab), 28 m when the ego at 24 m/s closes
on a car at 15 m/s), and one frame shows positions, not speeds: each car therefore trails a
motion streak to where it will be relative to the ego `trail_s` seconds on (toward the ego
for a car it is closing on, away for one pulling away, none at equal speed).
The frame is drawn directly in the ego's frame with OpenCV (road surfaces, markings, cars),
which is cheaper than rendering highway-env's world-aligned view and rotating it.
Colours follow highway-env's: the ego is yellow, traffic blue, crashed cars red.
"""

from __future__ import annotations

import cv2
import numpy as np
from highway_env.road.lane import AbstractLane, CircularLane, LineType, StraightLane

from gfpas.driving.frame import CameraSpec

GRASS = (70, 115, 55)
ROAD = (100, 100, 100)
MARKING = (235, 235, 235)
EGO = (235, 200, 40)
TRAFFIC = (50, 100, 220)
CRASHED = (220, 40, 40)
TRAIL = (200, 60, 200)
GAUGE = (250, 250, 250)
GAUGE_BACK = (0, 0, 0)

STRIPE_SPACING = 4.33 * 2  # m between dash starts (highway-env draws 4.33 m at its own scale)
STRIPE_LENGTH = 3.0
_SHIFT = 3  # fixed-point bits for sub-pixel drawing
_ONE = 1 << _SHIFT


def draw_speed_gauge(frame: np.ndarray, speed: float, spec: CameraSpec) -> np.ndarray:
    """The dashboard bar: the bottom `gauge_rows` rows, lit over speed / max of the width."""
    if spec.gauge_rows:
        lit = round(spec.width * min(max(speed / spec.gauge_max_speed, 0.0), 1.0))
        frame[spec.height - spec.gauge_rows :, :lit] = GAUGE
        frame[spec.height - spec.gauge_rows :, lit:] = GAUGE_BACK
    return frame


def lane_points(lane: AbstractLane, s: np.ndarray, lateral: float) -> np.ndarray:
    """World points of `lane` at longitudinal positions `s` and one lateral offset."""
    if type(lane) is StraightLane:
        return lane.start + s[:, None] * lane.direction + lateral * lane.direction_lateral
    if type(lane) is CircularLane:
        phi = lane.direction * s / lane.radius + lane.start_phase
        radius = lane.radius - lateral * lane.direction
        return lane.center + radius * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    return np.array([lane.position(float(x), lateral) for x in s]).reshape(-1, 2)


class EgoCamera:
    def __init__(self, spec: CameraSpec | None = None) -> None:
        self.spec = spec or CameraSpec()
        sp = self.spec
        ahead, right = sp.metres(np.array([0, sp.width]), np.array([0, sp.height]))
        self.view_radius_m = float(np.hypot(np.abs(ahead).max(), np.abs(right).max()))

    def _to_pixels(self, points: np.ndarray, origin: np.ndarray, heading: float) -> np.ndarray:
        sp = self.spec
        c, s = np.cos(heading), np.sin(heading)
        d = points - origin
        u = sp.ego_x + sp.forward_pixels_per_meter * (d[:, 0] * c + d[:, 1] * s)
        v = sp.height / 2 + sp.pixels_per_meter * (-d[:, 0] * s + d[:, 1] * c)
        return np.round(np.stack([u, v], axis=1) * _ONE).astype(np.int32)

    def render(self, road, ego) -> np.ndarray:
        sp = self.spec
        frame = np.empty((sp.height, sp.width, 3), dtype=np.uint8)
        frame[:] = GRASS
        origin, heading = np.asarray(ego.position, dtype=float), float(ego.heading)
        reach = self.view_radius_m + 2.0
        markings = []
        for lane in self._visible_lanes(road, origin, reach):
            s_here = lane.local_coordinates(origin)[0]
            lo = max(0.0, s_here - reach)
            hi = min(lane.length, s_here + reach)
            if hi <= lo:
                continue
            s = np.linspace(lo, hi, max(2, int((hi - lo) / 1.0) + 1))
            half = lane.width_at(0) / 2
            left = self._to_pixels(lane_points(lane, s, -half), origin, heading)
            right = self._to_pixels(lane_points(lane, s, half), origin, heading)
            cv2.fillPoly(frame, [np.vstack([left, right[::-1]])], ROAD, cv2.LINE_AA, _SHIFT)
            for side, edge in ((0, left), (1, right)):
                kind = lane.line_types[side]
                if kind in (LineType.CONTINUOUS, LineType.CONTINUOUS_LINE):
                    markings.append(edge)
                elif kind == LineType.STRIPED:
                    markings.extend(
                        self._dashes(lane, lo, hi, -half if side == 0 else half, origin, heading)
                    )
        if markings:
            cv2.polylines(frame, markings, False, MARKING, 1, cv2.LINE_AA, _SHIFT)
        positions = np.array([v.position for v in road.vehicles], dtype=float).reshape(-1, 2)
        offsets = positions - origin
        visible = np.hypot(offsets[:, 0], offsets[:, 1]) <= reach + 5.0
        shown = [v for v, seen in zip(road.vehicles, visible, strict=True) if seen]
        if shown:
            bodies = self._bodies(shown, origin, heading)
            if sp.trail_s > 0:
                self._trails(shown, bodies, ego, frame)
            for vehicle, body in zip(shown, bodies, strict=True):
                color = CRASHED if vehicle.crashed else EGO if vehicle is ego else TRAFFIC
                cv2.fillPoly(frame, [body], color, cv2.LINE_AA, _SHIFT)
        return frame

    def _visible_lanes(self, road, origin: np.ndarray, reach: float):
        for lanes in (lanes for to in road.network.graph.values() for lanes in to.values()):
            for lane in lanes:
                s, r = lane.local_coordinates(origin)
                if abs(r) > reach + lane.width_at(0):
                    continue
                if s < -reach or s > lane.length + reach:
                    continue
                yield lane

    def _dashes(self, lane, lo: float, hi: float, lateral: float, origin, heading) -> list:
        # Dashes fixed to the road (by absolute s), so they move past the camera as it drives.
        first = np.floor(lo / STRIPE_SPACING) * STRIPE_SPACING
        starts = np.arange(first, hi, STRIPE_SPACING)
        a = np.maximum(starts, lo)
        b = np.minimum(starts + STRIPE_LENGTH, hi)
        keep = b > a
        if not np.any(keep):
            return []
        # Three points a dash (ends and middle) so dashes bend with curved lanes.
        s = np.stack([a[keep], (a[keep] + b[keep]) / 2, b[keep]], axis=1).ravel()
        pixels = self._to_pixels(lane_points(lane, s, lateral), origin, heading)
        return list(pixels.reshape(-1, 3, 2))

    def _trails(self, vehicles: list, bodies: np.ndarray, ego, frame: np.ndarray) -> None:
        """Each car's body swept over its motion relative to the ego in the next `trail_s`."""
        sp = self.spec
        ego_velocity = float(ego.speed) * np.array([np.cos(ego.heading), np.sin(ego.heading)])
        c, s = np.cos(ego.heading), np.sin(ego.heading)
        for vehicle, body in zip(vehicles, bodies, strict=True):
            if vehicle is ego:
                continue
            velocity = float(vehicle.speed) * np.array(
                [np.cos(vehicle.heading), np.sin(vehicle.heading)]
            )
            dx, dy = (velocity - ego_velocity) * sp.trail_s
            shift = np.array(
                [
                    sp.forward_pixels_per_meter * (dx * c + dy * s),
                    sp.pixels_per_meter * (-dx * s + dy * c),
                ]
            )
            moved = body + np.round(shift * _ONE).astype(np.int32)
            hull = cv2.convexHull(np.vstack([body, moved]))
            cv2.fillConvexPoly(frame, hull, TRAIL, cv2.LINE_AA, _SHIFT)

    def _bodies(self, vehicles: list, origin, heading) -> np.ndarray:
        """Pixel corners (V, 4, 2) of the vehicles' rectangles."""
        centre = np.array([v.position for v in vehicles], dtype=float)
        yaw = np.array([v.heading for v in vehicles], dtype=float)
        half_l = np.array([v.LENGTH / 2 for v in vehicles])[:, None, None]
        half_w = np.array([v.WIDTH / 2 for v in vehicles])[:, None, None]
        forward = np.stack([np.cos(yaw), np.sin(yaw)], axis=1)[:, None, :]
        left = np.stack([-np.sin(yaw), np.cos(yaw)], axis=1)[:, None, :]
        signs = np.array([(1, 1), (1, -1), (-1, -1), (-1, 1)], dtype=float)
        corners = (
            centre[:, None, :]
            + signs[None, :, :1] * half_l * forward
            + signs[None, :, 1:] * half_w * left
        )
        return self._to_pixels(corners.reshape(-1, 2), origin, heading).reshape(-1, 4, 2)
