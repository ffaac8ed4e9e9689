"""The search's controller and child-training configs: `task.controller` and `task.child` of
task=search.

Plain dataclasses, apart from the torch and Lightning code that uses them
(:mod:`gfpas.search.controller`, :mod:`gfpas.search.children`), so that the config schema
loads without either.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class Decoding(str, Enum):
    greedy = "greedy"
    sample = "sample"


@dataclass
class ControllerConfig:
    hidden: int = 10
    layers: int = 3
    # Weights start from Laplace(0, init_scale), the paper's initialisation.
    init_scale: float = 0.07
    decoding: Decoding = Decoding.greedy

    def __post_init__(self) -> None:
        self.decoding = Decoding(self.decoding)
        for key in ("hidden", "layers"):
            if getattr(self, key) < 1:
                raise ValueError(
                    f"task.controller.{key}={getattr(self, key)!r} is not allowed: must be >= 1"
                )
        if self.init_scale <= 0:
            raise ValueError(
                f"task.controller.init_scale={self.init_scale!r} is not allowed: must be > 0"
            )


@dataclass
class LocalityConfig:
    """Keeps the ES a local search. After each iteration its perturbation size is multiplied
    by `factor` if fewer than a fraction `target` of the perturbed controllers decoded a child
    other than the centre's, else divided by it. The ES widens the controller's margins around
    a good child (it maximises the reward averaged over its perturbations) until, at a fixed
    size, no perturbation changes a decision and the search stands still; a size fixed large
    enough for that late phase makes the early perturbations random samples. `factor` 1 keeps
    the optimizer's sizes (the noise ablation compares them)."""

    target: float = 0.5
    factor: float = 1.2

    def __post_init__(self) -> None:
        if not 0 < self.target < 1:
            raise ValueError(
                f"task.locality.target={self.target!r} is not allowed: must be in (0, 1)"
            )
        if self.factor < 1:
            raise ValueError(f"task.locality.factor={self.factor!r} is not allowed: must be >= 1")


@dataclass
class EvolutionConfig:
    """Regularised (aging) evolution, Real et al. 2019: each step, the best of `sample`
    members drawn (with replacement) from the `population` youngest children is mutated in one
    decision, and the child replaces the oldest member. The first `population` children are
    drawn as random search draws them."""

    population: int = 20
    sample: int = 5

    def __post_init__(self) -> None:
        for key in ("population", "sample"):
            if getattr(self, key) < 1:
                raise ValueError(
                    f"task.evolution.{key}={getattr(self, key)!r} is not allowed: must be >= 1"
                )


@dataclass
class ChildTrainingConfig:
    """`epochs` for a child of one layer, `epochs_per_layer` more for each further layer (the
    paper: "starting from 20 epochs, depending on which layer we are at")."""

    epochs: int = 5
    epochs_per_layer: int = 0
    # Frames of the train / val splits a child sees (evenly spaced); null for all.
    train_frames: int | None = 1000
    val_frames: int | None = 400
    batch_size: int = 64
    lr: float = 1.0e-3

    def __post_init__(self) -> None:
        for key in ("epochs", "batch_size", "train_frames", "val_frames"):
            value = getattr(self, key)
            if value is not None and value < 1:
                raise ValueError(f"task.child.{key}={value!r} is not allowed: must be >= 1")
        if self.epochs_per_layer < 0:
            raise ValueError(
                f"task.child.epochs_per_layer={self.epochs_per_layer!r} is not allowed: "
                "must be >= 0"
            )
        if self.lr <= 0:
            raise ValueError(f"task.child.lr={self.lr!r} is not allowed: must be > 0")

    def epochs_for(self, layers: int) -> int:
        """Epochs of a child of `layers` hidden layers (conv and fc)."""
        return self.epochs + self.epochs_per_layer * max(layers - 1, 0)


@dataclass
class HalvingConfig:
    """A successive-halving screen of the children (beyond the paper; one rung of
    asynchronous successive halving, Li et al. 2020): every new child first trains `epochs`
    epochs, and only one whose screened R1 is among the best `keep` of the screened R1s of the
    run so far (itself included) is trained in full. 0 epochs: no screen, every child trains
    in full (the paper's search)."""

    epochs: int = 0
    keep: float = 0.25

    def __post_init__(self) -> None:
        if self.epochs < 0:
            raise ValueError(
                f"task.halving.epochs={self.epochs!r} is not allowed: must be >= 0 (0: no screen)"
            )
        if not 0 < self.keep <= 1:
            raise ValueError(f"task.halving.keep={self.keep!r} is not allowed: must be in (0, 1]")
