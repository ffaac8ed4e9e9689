"""The adaptation's convergence test, safeguard and perturbation choice: `task.convergence`,
`task.safeguard` and `task.perturbation` of task=adapt.

Plain types, apart from the torch and highway-env code that uses them
(:mod:`gfpas.adapt.lifetime`, :mod:`gfpas.adapt.policy`), so that the config schema loads
without either.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


@dataclass
class ConvergenceConfig:
    """Converged: the centre policy's mean reward % over its fixed episodes is at least
    `level` − `tolerance` (the paper: 100 % of the reward). `window` is the number of recent
    perturbed-policy episodes the logged `averaged_reward_pct` averages."""

    level: float = 100.0
    tolerance: float = 5.0
    window: int = 20

    def __post_init__(self) -> None:
        if not 0 < self.level <= 100:
            raise ValueError(f"task.convergence.level={self.level!r} is not allowed: in (0, 100]")
        if self.tolerance < 0:
            raise ValueError(
                f"task.convergence.tolerance={self.tolerance!r} is not allowed: must be >= 0"
            )
        if self.window < 1:
            raise ValueError(f"task.convergence.window={self.window!r} is not allowed: >= 1")


class Comparison(str, Enum):
    """What the safeguard compares a step's centre against (SafeguardConfig.compare)."""

    fixed = "fixed"
    paired = "paired"


@dataclass
class SafeguardConfig:
    """Steps that make the centre worse are taken back.

    At the top of each iteration, after the centre has driven its fixed episodes, the step
    that made it is judged. When the centre drove worse by more than `tolerance` reward points
    (or, with a `margin`, better by less than `margin` points: a step must clear it to stay),
    the loop goes back to the last centre it kept (with Adam, its moments as they were then)
    and multiplies the step size by `shrink`, so the next step is shorter and along new
    directions. The episodes of a step taken back still count in the lifetime, and its
    iteration in the budget. After a step kept, the step size is multiplied by `grow`, never
    above the schedule's (1: it only shrinks), so a run that took steps back can lengthen them
    again once they keep working. `enabled=false`: every step is kept (the paper's loop).

    `compare` says what "worse" is measured on:

    - `paired` (default): the centre and the centre kept last both drive the same fresh
      episodes, new seeds each iteration, as many as the fixed ones; "worse" is the centre's
      mean reward % there against the kept one's. It costs twice the centre's episodes per
      iteration.
    - `fixed`: the centre's reward % on its fixed episodes, against the best centre kept so
      far. The best of many drives of the same few episodes is an optimistic bar, and the
      centre it keeps is the one that happened to suit those episodes: measured at `quick`,
      its kept centres improved little on held-out episodes (docs/adaptation.md).
    """

    # The plain safeguard's values; task=adapt's own defaults (conf/task/adapt.yaml) are
    # margin 3 and shrink 1, measured in docs/adaptation.md.
    enabled: bool = True
    tolerance: float = 0.0
    margin: float = 0.0
    errors: float = 0.0
    shrink: float = 0.5
    grow: float = 1.0
    compare: Comparison = Comparison.paired

    def __post_init__(self) -> None:
        if self.tolerance < 0:
            raise ValueError(
                f"task.safeguard.tolerance={self.tolerance!r} is not allowed: must be >= 0"
            )
        if self.margin < 0:
            raise ValueError(f"task.safeguard.margin={self.margin!r} is not allowed: must be >= 0")
        if self.errors < 0:
            raise ValueError(f"task.safeguard.errors={self.errors!r} is not allowed: must be >= 0")
        if self.errors > 0 and self.tolerance > 0:
            raise ValueError(
                f"task.safeguard.errors={self.errors!r} with tolerance={self.tolerance!r} is not "
                "allowed: errors ask for evidence of a gain, tolerance lets a loss stand"
            )
        if self.margin > 0 and self.tolerance > 0:
            raise ValueError(
                f"task.safeguard.margin={self.margin!r} with tolerance={self.tolerance!r} is not "
                "allowed: they set one threshold from either side, so one of them must be 0"
            )
        if not 0 < self.shrink <= 1:
            raise ValueError(f"task.safeguard.shrink={self.shrink!r} is not allowed: in (0, 1]")
        if self.grow < 1:
            raise ValueError(f"task.safeguard.grow={self.grow!r} is not allowed: must be >= 1")
        try:
            self.compare = Comparison(self.compare)
        except ValueError:
            raise ValueError(
                f"task.safeguard.compare={self.compare!r} is not allowed: one of "
                f"{[c.value for c in Comparison]}"
            ) from None
        if self.errors > 0 and self.compare is not Comparison.paired:
            raise ValueError(
                f"task.safeguard.errors={self.errors!r} with compare={self.compare.value!r} is not "
                "allowed: standard errors need the paired episodes (compare=paired)"
            )


class Perturbation(str, Enum):
    """How the optimizer's coordinates map onto the policy's weights."""

    # weights = θ0 + s ⊙ z, s the RMS of each weight's layer: z is in units of the layer's
    # own scale, so one noise scale perturbs a 0.006-RMS and a 0.08-RMS layer alike
    # (parameter-space noise, Plappert et al. 2018).
    layer_relative = "layer_relative"
    # weights = θ0 + z: the paper's raw Laplace(0, 0.07) on every weight.
    absolute = "absolute"
