"""A perturbation size chosen by what it does to the policy: the noise scale at which perturbed
copies of the starting policy move its actions by a target share of their range.

The same layer-relative scale moves different networks' actions by different amounts (measured
with benchmarks/perturbation_size.py at scale 0.1: bojarski 1.9 / 4.3 / 4.6 % of the steering,
throttle and brake ranges, the large network 0.8 / 0.8 / 1.9 %), so one scale is too gentle for
one model or too rough for another. `task.action_change_pct` asks for the move instead; the
scale is found on fixed frames with fixed directions, so it is a function of the starting
policy, the frames and the seed, and a resumed run finds the same one.
"""

from __future__ import annotations

import numpy as np
import torch

from gfpas.adapt.policy import Parameterisation, PolicyFamily
from gfpas.es import noise
from gfpas.es.config import Noise

# Widths of the action ranges: steering [-1, 1], throttle [0, 1], brake [0, 1].
ACTION_RANGES = np.array([2.0, 1.0, 1.0])


def _actions(family: PolicyFamily, weights: np.ndarray, frames: torch.Tensor) -> np.ndarray:
    with torch.no_grad():
        out = family.load(weights)(frames).numpy()
    return np.clip(out, [-1.0, 0.0, 0.0], [1.0, 1.0, 1.0])


def action_change_pct(
    family: PolicyFamily,
    parameterisation: Parameterisation,
    directions: np.ndarray,
    frames: np.ndarray,
    scale: float,
) -> float:
    """Mean |Δaction| over the frames, the three actions and the members θ ± scale·Δᵢ, in % of
    each action's range. The family's model is left holding the starting weights."""
    batch = torch.from_numpy(np.ascontiguousarray(frames))
    start = _actions(family, parameterisation.origin, batch)
    moved = [
        np.abs(_actions(family, parameterisation.weights(sign * scale * z), batch) - start)
        / ACTION_RANGES
        for z in directions
        for sign in (1.0, -1.0)
    ]
    family.load(parameterisation.origin)
    return 100.0 * float(np.mean(moved))


def calibrated_scale(
    family: PolicyFamily,
    parameterisation: Parameterisation,
    frames: np.ndarray,
    noise_kind: Noise,
    target_pct: float | None,
    start: float,
    seed: int,
    directions: int = 2,
    steps: int = 4,
) -> tuple[float, float]:
    """The noise scale and the action change it gives. `target_pct` None: `start` as it is;
    else the scale found by `steps` proportional corrections from `start` (the change grows
    about linearly with small scales), rounded to 4 significant digits so that a rerun whose
    float sums differ in the last bits (another thread count) still draws the same
    perturbations and resumes bit for bit."""
    rng = np.random.default_rng(seed)
    unit = noise.sample(noise_kind, 1.0, rng, (directions, parameterisation.origin.size))
    scale = start
    if target_pct is not None:
        for _ in range(steps):
            measured = action_change_pct(family, parameterisation, unit, frames, scale)
            # A network whose actions do not move at all (saturated) gets a ten times larger try.
            scale *= target_pct / measured if measured > 0 else 10.0
        scale = float(f"{scale:.4g}")
    return scale, action_change_pct(family, parameterisation, unit, frames, scale)
