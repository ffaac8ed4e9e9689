"""The optimizer's configuration: a plain dataclass, also the schema of the `optimizer/` group."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum


class Noise(str, Enum):
    """Distribution of each coordinate of a perturbation direction Δ."""

    laplace = "laplace"
    gaussian = "gaussian"
    rademacher = "rademacher"


class Estimator(str, Enum):
    """How a pair of measurements y± becomes a gradient estimate.

    spsa: the paper's Eq. 4, (y⁺ − y⁻) / (2c·Δᵢ) per coordinate.
    es:   Salimans-style, (y⁺ − y⁻) / (2c) · Δᵢ / E[Δᵢ²].
    """

    spsa = "spsa"
    es = "es"


class StepRule(str, Enum):
    sgd = "sgd"
    adam = "adam"


class FitnessShaping(str, Enum):
    none = "none"
    centered_rank = "centered_rank"
    utility = "utility"


def _require(condition: bool, key: str, value: object, allowed: str) -> None:
    if not condition:
        raise ValueError(f"optimizer.{key}={value!r} is not allowed: {key} must be {allowed}")


@dataclass
class OptimizerConfig:
    """Two-sided perturbation optimizer (paper Sec. 3.1) with Spall's gain sequences.

    The iterate moves by a_k = a / (k + 1 + A)^alpha along the estimate (SGD), or a_k is
    Adam's learning rate; perturbations are θ ± c_k Δ with c_k = c / (k + 1)^gamma.
    """

    noise: Noise = Noise.laplace
    # Laplace: scale b; Gaussian: standard deviation σ; Rademacher: magnitude of ±s.
    scale: float = 0.07
    estimator: Estimator = Estimator.es
    # K antithetic directions per iteration, so 2K evaluations.
    population: int = 8
    c: float = 1.0
    gamma: float = 0.101
    step: StepRule = StepRule.adam
    a: float = 0.01
    A: float = 0.0
    alpha: float = 0.0
    adam_beta1: float = 0.9
    adam_beta2: float = 0.999
    adam_eps: float = 1.0e-8
    weight_decay: float = 0.0
    fitness_shaping: FitnessShaping = FitnessShaping.none
    # Both members of a pair are evaluated with the same evaluation seed.
    common_random_numbers: bool = True
    # > 0: directions are slices of one shared table of this many noise coordinates, built
    # once from noise_table_seed (Salimans et al. 2017); 0: K·n fresh draws per iteration.
    noise_table_size: int = 0
    noise_table_seed: int = 0

    def __post_init__(self) -> None:
        # Hydra builds this dataclass through OmegaConf.to_object, so a bad override stops here,
        # at composition, before any work is done.
        self.noise = Noise(self.noise)
        self.estimator = Estimator(self.estimator)
        self.step = StepRule(self.step)
        self.fitness_shaping = FitnessShaping(self.fitness_shaping)
        # Every bound is also a finiteness check: an infinite gain, epsilon or decay turns the
        # iterate into inf or nan at the first step.
        positive, non_negative = "a finite number > 0", "a finite number >= 0"
        _require(math.isfinite(self.scale) and self.scale > 0, "scale", self.scale, positive)
        _require(self.population >= 1, "population", self.population, "an integer >= 1")
        _require(
            self.noise_table_size >= 0, "noise_table_size", self.noise_table_size, "an integer >= 0"
        )
        _require(math.isfinite(self.c) and self.c > 0, "c", self.c, positive)
        _require(math.isfinite(self.a) and self.a > 0, "a", self.a, positive)
        _require(math.isfinite(self.A) and self.A >= 0, "A", self.A, non_negative)
        _require(0 <= self.alpha <= 1, "alpha", self.alpha, "in [0, 1]")
        _require(0 <= self.gamma <= 1, "gamma", self.gamma, "in [0, 1]")
        _require(0 <= self.adam_beta1 < 1, "adam_beta1", self.adam_beta1, "in [0, 1)")
        _require(0 <= self.adam_beta2 < 1, "adam_beta2", self.adam_beta2, "in [0, 1)")
        _require(
            math.isfinite(self.adam_eps) and self.adam_eps > 0, "adam_eps", self.adam_eps, positive
        )
        _require(
            math.isfinite(self.weight_decay) and self.weight_decay >= 0,
            "weight_decay",
            self.weight_decay,
            non_negative,
        )
