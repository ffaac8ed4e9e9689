"""Ask/tell interface of the two-sided perturbation optimizer (paper Eq. 1-4)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gfpas.es import estimators, noise, schedules, updates
from gfpas.es.config import OptimizerConfig, StepRule
from gfpas.es.state import ESState

_SEED_BOUND = 2**31 - 1


@dataclass(frozen=True)
class Population:
    """The 2K candidates θ ± c_k Δᵢ of one iteration, formed on demand.

    Member j is direction j // 2 with sign + for even j and − for odd j; `seeds[j]` is the
    evaluation seed of member j (shared within a pair under common random numbers). `deltas`
    is a (K, n) array, or with a shared noise table K read-only slices of it, whose start
    offsets are `offsets` (what a worker holding the same table needs).
    """

    center: np.ndarray
    deltas: Sequence[np.ndarray]
    c: float
    seeds: np.ndarray
    offsets: np.ndarray | None = None
    # The noise table's key (noise, scale, size, seed) when `offsets` index one.
    table_key: tuple | None = None

    def __len__(self) -> int:
        return 2 * len(self.deltas)

    def candidate(self, j: int) -> np.ndarray:
        return perturbed(self.center, self.c, j, self.deltas[j // 2])


def perturbed(center: np.ndarray, c: float, member: int, delta: np.ndarray) -> np.ndarray:
    """Member `member` of a population along its direction `delta`: θ + cΔ for even members,
    θ − cΔ for odd ones, in float32. Every backend forms its candidates with this, so all
    evaluate the same vectors."""
    return center + np.float32((-1.0 if member % 2 else 1.0) * c) * delta


@dataclass(frozen=True)
class StepInfo:
    iteration: int
    mean_value: float
    max_value: float
    best_value: float
    gradient_norm: float
    step_size: float
    perturbation_size: float
    evaluations: int


class GradientFreeOptimizer:
    def __init__(self, cfg: OptimizerConfig) -> None:
        self.cfg = cfg
        self._delta_second_moment = noise.second_moment(cfg.noise, cfg.scale)
        self._table: noise.NoiseTable | None = None

    def table(self) -> noise.NoiseTable | None:
        """The shared noise table (built on first use), or None when directions are drawn
        afresh (optimizer.noise_table_size=0)."""
        if self.cfg.noise_table_size and self._table is None:
            self._table = noise.NoiseTable(
                self.cfg.noise, self.cfg.scale, self.cfg.noise_table_size, self.cfg.noise_table_seed
            )
        return self._table

    def init(self, theta0: np.ndarray, seed: int) -> ESState:
        theta = np.array(theta0, dtype=np.float32).ravel()
        adam = self.cfg.step is StepRule.adam
        return ESState(
            theta=theta,
            rng_state=np.random.Generator(np.random.PCG64(seed)).bit_generator.state,
            adam_m=np.zeros_like(theta) if adam else None,
            adam_v=np.zeros_like(theta) if adam else None,
        )

    def ask(self, state: ESState) -> tuple[Population, ESState]:
        rng = np.random.Generator(np.random.PCG64())
        rng.bit_generator.state = state.rng_state
        k = self.cfg.population
        table, offsets = self.table(), None
        if table is None:
            deltas = noise.sample(self.cfg.noise, self.cfg.scale, rng, (k, state.dim))
        else:
            if state.dim > len(table):
                raise ValueError(
                    f"optimizer.noise_table_size={len(table)} is not allowed for {state.dim} "
                    f"parameters: it must be at least the dimension (ideally many times it)"
                )
            offsets = table.offsets(rng, k, state.dim)
            deltas = table.directions(offsets, state.dim)
        if self.cfg.common_random_numbers:
            seeds = np.repeat(rng.integers(0, _SEED_BOUND, size=k), 2)
        else:
            seeds = rng.integers(0, _SEED_BOUND, size=2 * k)
        population = Population(
            center=state.theta,
            deltas=deltas,
            c=schedules.perturbation_size(self.cfg, state.iteration),
            seeds=seeds,
            offsets=offsets,
            table_key=None if table is None else table.key,
        )
        return population, state.replace(rng_state=rng.bit_generator.state)

    def tell(
        self, state: ESState, population: Population, values: np.ndarray
    ) -> tuple[ESState, StepInfo]:
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (len(population),):
            raise ValueError(
                f"tell() needs one value per population member: expected shape "
                f"({len(population)},), got {values.shape}"
            )
        if not np.all(np.isfinite(values)):
            bad = np.flatnonzero(~np.isfinite(values)).tolist()
            raise ValueError(f"objective returned non-finite values for members {bad}")
        shaped = estimators.shape_fitness(values, self.cfg.fitness_shaping)
        gradient = estimators.estimate_gradient(
            self.cfg.estimator,
            population.deltas,
            shaped[0::2],
            shaped[1::2],
            population.c,
            self._delta_second_moment,
        )
        lr = schedules.step_size(self.cfg, state.iteration) * state.step_scale
        with np.errstate(over="ignore", invalid="ignore"):  # checked just below, with context
            theta, adam_m, adam_v = updates.apply_update(
                self.cfg, state.theta, gradient, lr, state.adam_m, state.adam_v, state.iteration + 1
            )
        if not np.all(np.isfinite(theta)):
            raise FloatingPointError(
                f"iteration {state.iteration}: the update made parameters non-finite "
                f"(step size {lr:.3g}, estimate norm {np.linalg.norm(gradient):.3g}); "
                "lower optimizer.a or use optimizer.step=adam"
            )
        best = max(state.best_value, float(values.max()))
        evaluations = state.evaluations + len(population)
        new_state = state.replace(
            theta=theta,
            iteration=state.iteration + 1,
            adam_m=adam_m,
            adam_v=adam_v,
            best_value=best,
            evaluations=evaluations,
        )
        info = StepInfo(
            iteration=state.iteration,
            mean_value=float(values.mean()),
            max_value=float(values.max()),
            best_value=best,
            gradient_norm=float(np.linalg.norm(gradient)),
            step_size=lr,
            perturbation_size=population.c,
            evaluations=evaluations,
        )
        return new_state, info
