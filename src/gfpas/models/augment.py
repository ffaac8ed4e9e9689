"""Photometric augmentation of training frames: `task.augment` of task=bc.

The source domain renders six visual conditions (`driving/conditions.py`) over the same roads;
a network that has seen each condition in only some of its 80 episodes learns where the road is
in each tone separately. Each training frame is therefore redrawn with a random brightness,
contrast and colour cast and a little sensor noise, so what stays the same across conditions
(markings, cars and streaks against the road) is what predicts the action. The dashboard gauge
is left as drawn: it is lit under every condition.

A light module (torch is imported only when frames are augmented): the task configs import
the schema without loading torch.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

# Beyond these a frame is mostly black or white: log ranges of ±2 scale by ×0.14 to ×7.4.
MAX_LOG_RANGE = 2.0
MAX_NOISE = 64.0


@dataclass
class AugmentConfig:
    """Ranges of the per-frame draws; all 0 trains on the frames as collected (the paper's).

    `gain`, `contrast` and `tint` are bounds on natural logs, drawn uniformly: gain 0.5 scales a
    frame's brightness by ×0.61 to ×1.65, contrast scales each pixel's distance from the
    frame's mean, tint scales each colour channel on its own. `noise` is the standard
    deviation of Gaussian pixel noise on the 0-255 scale.
    """

    gain: float = 0.0
    contrast: float = 0.0
    tint: float = 0.0
    noise: float = 0.0

    def __post_init__(self) -> None:
        for key, value in asdict(self).items():
            high = MAX_NOISE if key == "noise" else MAX_LOG_RANGE
            if not 0.0 <= value <= high:
                raise ValueError(
                    f"task.augment.{key}={value!r} is not allowed: must be in [0, {high:g}]"
                )

    @property
    def enabled(self) -> bool:
        return any(asdict(self).values())


def augment_frames(x, augment: dict, keep_bottom_rows: int):
    """Float (N, 3, H, W) frames on the 0-255 scale, each redrawn under `augment`'s ranges
    (an :class:`AugmentConfig` as a dict) with torch's global generator, except their bottom
    `keep_bottom_rows` rows; clipped to [0, 255]."""
    import torch

    n = x.shape[0]
    rows = x.shape[2] - keep_bottom_rows

    def log_uniform(bound: float, *shape: int) -> torch.Tensor:
        return torch.exp((torch.rand(n, *shape, device=x.device) * 2 - 1) * bound)

    scene = x[:, :, :rows]
    mean = scene.mean(dim=(1, 2, 3), keepdim=True)
    scene = mean + (scene - mean) * log_uniform(augment["contrast"], 1, 1, 1)
    scene = scene * log_uniform(augment["gain"], 1, 1, 1) * log_uniform(augment["tint"], 3, 1, 1)
    if augment["noise"]:
        scene = scene + torch.randn_like(scene) * augment["noise"]
    return torch.cat([scene.clamp(0.0, 255.0), x[:, :, rows:]], dim=2)
