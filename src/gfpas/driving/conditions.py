"""Visual conditions (weather and lighting) applied to camera frames with OpenCV.

The paper's source domain drove in sunny, overcast day, overcast night, rain day, fog day and
thunderstorm day; its held-out test set was rain night, thunderstorm night and snow day. Each
condition here is a short chain of effects on the rendered frame. Randomness (rain streaks,
flakes, lightning) comes from the episode's generator, so a seeded episode renders the same
frames. Every condition keeps road markings, the ego and traffic distinguishable from the road
near the ego (tests/test_conditions.py measures it).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    # Only named in annotations: camera.py imports highway-env, and the domain schema, which
    # imports this module for the condition names, must load without it.
    from gfpas.driving.camera import CameraSpec

SOURCE_CONDITIONS = (
    "sunny",
    "overcast_day",
    "overcast_night",
    "rain_day",
    "fog_day",
    "thunderstorm_day",
)
TARGET_CONDITIONS = ("rain_night", "thunderstorm_night", "snow_day")
CONDITIONS = SOURCE_CONDITIONS + TARGET_CONDITIONS

Effect = Callable[[np.ndarray, np.random.Generator, "CameraSpec"], np.ndarray]


def _tone(gain: float, contrast: float, saturation: float, tint=(1.0, 1.0, 1.0)) -> Effect:
    """Saturation about the pixel's grey, contrast about mid-grey, then a tinted gain: one
    affine map of the RGB vector, applied by cv2.transform."""
    mix = saturation * np.eye(3) + (1 - saturation) / 3 * np.ones((3, 3))
    scale = gain * np.diag(tint)
    matrix = np.hstack([scale @ (contrast * mix), scale @ np.full((3, 1), 128 * (1 - contrast))])
    matrix = matrix.astype(np.float32)

    def apply(frame, rng, spec):
        return cv2.transform(np.asarray(frame, dtype=np.float32), matrix)

    return apply


def _night(ambient: float, headlight: float) -> Effect:
    """Dark everywhere but a headlight cone ahead of the ego."""
    cache: dict[CameraSpec, np.ndarray] = {}

    def light_map(spec: CameraSpec) -> np.ndarray:
        if spec not in cache:
            y, x = np.mgrid[0 : spec.height, 0 : spec.width].astype(np.float32)
            dx, dy = spec.metres(x, y)
            ahead = np.clip(dx, 0, None)
            cone = np.exp(-((dy / (1.5 + 0.35 * ahead)) ** 2)) * np.exp(-ahead / 35.0)
            cone *= (dx > -1.0).astype(np.float32)
            glow = np.exp(-(dx**2 + dy**2) / 20.0)
            cache[spec] = (ambient + headlight * np.maximum(cone, 0.6 * glow))[..., None]
        return cache[spec]

    def apply(frame, rng, spec):
        return frame.astype(np.float32) * light_map(spec)

    return apply


def _fog(visibility_m: float, colour=(200.0, 200.0, 205.0)) -> Effect:
    cache: dict[CameraSpec, np.ndarray] = {}

    def apply(frame, rng, spec):
        if spec not in cache:
            y, x = np.mgrid[0 : spec.height, 0 : spec.width].astype(np.float32)
            dist = np.hypot(*spec.metres(x, y))
            cache[spec] = (1.0 - np.exp(-dist / visibility_m))[..., None] * 0.85
        alpha = cache[spec]
        return frame.astype(np.float32) * (1 - alpha) + np.array(colour, np.float32) * alpha

    return apply


def _rain(streaks: int, length_px: int, brightness: float) -> Effect:
    def apply(frame, rng, spec):
        f = np.ascontiguousarray(frame, dtype=np.float32)
        layer = np.zeros(f.shape[:2], dtype=np.float32)
        xs = rng.integers(0, spec.width, streaks)
        ys = rng.integers(0, spec.height, streaks)
        for x, y in zip(xs.tolist(), ys.tolist(), strict=True):
            cv2.line(layer, (x, y), (x - length_px // 3, y + length_px), 1.0, 1, cv2.LINE_AA)
        f = cv2.GaussianBlur(f, (3, 3), 0.6)
        return f * (1 - 0.35 * layer[..., None]) + brightness * 0.35 * layer[..., None]

    return apply


def _lightning(probability: float, gain: float) -> Effect:
    def apply(frame, rng, spec):
        f = frame.astype(np.float32)
        return f * gain + 30.0 if rng.random() < probability else f

    return apply


def _snow(flakes: float, cover: float) -> Effect:
    def apply(frame, rng, spec):
        f = frame.astype(np.float32)
        f = f * (1 - cover) + 235.0 * cover
        mask = rng.random(f.shape[:2]) < flakes
        f[mask] = 245.0
        return f

    return apply


_CHAINS: dict[str, tuple[Effect, ...]] = {
    "sunny": (_tone(1.05, 1.05, 1.1, (1.03, 1.0, 0.95)),),
    "overcast_day": (_tone(0.85, 0.8, 0.55),),
    "overcast_night": (_tone(1.0, 0.9, 0.5, (0.85, 0.9, 1.15)), _night(0.25, 0.9)),
    "rain_day": (_tone(0.75, 0.8, 0.6, (0.95, 0.97, 1.05)), _rain(45, 7, 200.0)),
    "fog_day": (_tone(0.95, 0.85, 0.7), _fog(28.0)),
    "thunderstorm_day": (
        _tone(0.55, 0.8, 0.5, (0.9, 0.92, 1.05)),
        _rain(80, 9, 190.0),
        _lightning(0.08, 1.8),
    ),
    "rain_night": (
        _tone(1.0, 0.9, 0.5, (0.85, 0.9, 1.15)),
        _night(0.2, 0.9),
        _rain(50, 7, 150.0),
    ),
    "thunderstorm_night": (
        _tone(1.0, 0.85, 0.45, (0.85, 0.9, 1.15)),
        _night(0.18, 0.85),
        _rain(90, 9, 150.0),
        _lightning(0.08, 2.5),
    ),
    "snow_day": (_tone(1.1, 0.7, 0.5, (0.97, 1.0, 1.05)), _snow(0.02, 0.25)),
}


def apply_condition(
    name: str, frame: np.ndarray, rng: np.random.Generator, spec: CameraSpec
) -> np.ndarray:
    """The frame as seen under condition `name` (uint8 RGB, same shape)."""
    if name not in _CHAINS:
        raise ValueError(f"condition={name!r} is not allowed: choose one of {list(CONDITIONS)}")
    out = frame
    for effect in _CHAINS[name]:
        out = effect(out, rng, spec)
    return np.clip(out, 0, 255).astype(np.uint8)


def condition_grid(frames: dict[str, list[np.ndarray]], scale: int = 2) -> np.ndarray:
    """One row per condition (its name on the left), one column per sample frame."""
    rows = []
    for name, row in frames.items():
        strip = np.concatenate(row, axis=1)
        strip = cv2.resize(strip, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        label = np.full((strip.shape[0], 170, 3), 255, dtype=np.uint8)
        cv2.putText(
            label,
            name,
            (6, strip.shape[0] // 2 + 5),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            (0, 0, 0),
            1,
            cv2.LINE_AA,
        )
        rows.append(np.concatenate([label, strip], axis=1))
    return np.concatenate(rows, axis=0)
