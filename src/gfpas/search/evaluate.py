"""Reward of a decoded child: penalties for the ones that cannot or may not be trained, else
R = R1 − λ(R1)·R2 from its R1. The search loops call an :class:`Evaluator`; R1 comes from a
(cached) training (:class:`ChildEvaluator`) or from the benchmark's surrogate
(:mod:`gfpas.search.surrogate`), so both go through the same penalties and reward."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np

from gfpas.es.backends import EvaluationBackend
from gfpas.models.arch import ArchSpec
from gfpas.models.builder import ArchitectureError, parameter_count
from gfpas.search import reward as rewards
from gfpas.search.children import ChildRecord, ChildTrainer
from gfpas.search.reward import RewardConfig


@dataclass(frozen=True)
class Evaluation:
    arch: str
    # trained | screened (a successive-halving screen's short training only, not promoted to
    # the full one: gfpas.search.halving) | over_budget | collapsed
    status: str
    reward: float
    r1: float | None
    r2: int | None
    cache_hit: bool
    # The child's cache key; None for children that were not trained.
    key: str | None
    # The trained child's training loss fell from its first epoch to its last, its validation
    # loss did not (gfpas.search.children.ChildRecord.overfits).
    overfits: bool = False
    # Epochs the child trained (its record's); None: penalised, or scored by the surrogate,
    # which trains nothing.
    epochs: int | None = None

    def to_json(self) -> dict:
        return asdict(self)


class Evaluator(Protocol):
    def __call__(self, spec: ArchSpec) -> Evaluation: ...

    def budget_key(self, spec: ArchSpec) -> str | None:
        """The key a child would count against the budget under (its cache key), or None for
        a child that is penalised, not trained. Costs no training."""
        ...

    def prefetch(self, specs: Sequence[ArchSpec]) -> None:
        """Get these children's R1 ready, all at once (in parallel where the evaluator can),
        so that calls for them that follow answer at once; they must not be penalised."""
        ...


class R1Result(NamedTuple):
    """What scoring a child that may be trained gives."""

    r1: float
    key: str
    # Known before: found in the cache.
    cache_hit: bool
    overfits: bool = False
    epochs: int | None = None


R1Source = Callable[[ArchSpec], R1Result]


def penalty(spec: ArchSpec, cfg: RewardConfig) -> Evaluation | None:
    """The child's penalty if it collapses or is over the parameter budget, else None."""
    arch = spec.canonical()
    try:
        r2 = parameter_count(spec)
    except ArchitectureError:
        return Evaluation(arch, "collapsed", rewards.collapse_penalty(cfg), None, None, False, None)
    if rewards.over_budget(cfg, r2):
        return Evaluation(
            arch, "over_budget", rewards.budget_penalty(cfg, r2), None, r2, False, None
        )
    return None


def score(spec: ArchSpec, cfg: RewardConfig, r1_of: R1Source) -> Evaluation:
    """The child's penalty if it collapses or is over the parameter budget (`r1_of` is not
    called), else its reward from `r1_of`."""
    penalised = penalty(spec, cfg)
    if penalised is not None:
        return penalised
    result = r1_of(spec)
    r2 = parameter_count(spec)
    return Evaluation(
        spec.canonical(),
        "trained",
        rewards.reward(cfg, result.r1, r2),
        result.r1,
        r2,
        result.cache_hit,
        result.key,
        result.overfits,
        result.epochs,
    )


class ChildTraining:
    """A backend's chunk evaluator that trains children where the backend's workers run: one
    ChildTrainer per worker (its arguments: the ChildTrainer's), one [ArchSpec dict, epochs]
    per member (epochs None: the config's rule, see ChildTrainer.epochs); each child's record
    comes back (and is in the worker's cache too)."""

    def __init__(self, *trainer_args: Any) -> None:
        self.trainer = ChildTrainer(*trainer_args)

    def __call__(self, candidates: np.ndarray, members: list[list]) -> list[dict]:
        return [
            self.trainer.train(ArchSpec.from_dict(spec), epochs)[0].to_json()
            for spec, epochs in members
        ]


class ChildEvaluator:
    """Children trained by `trainer` (in this process), or with `backend` (its chunk
    evaluator a ChildTraining of the same trainer's arguments) when the loop prefetches a
    population's children: its workers train them at once, and the calls that follow read the
    cache. `epochs`: every child trains that many (a successive-halving screen,
    gfpas.search.halving); None: the trainer's rule for the child's depth."""

    def __init__(
        self,
        trainer: ChildTrainer,
        cfg: RewardConfig,
        backend: EvaluationBackend | None = None,
        epochs: int | None = None,
    ) -> None:
        self.trainer = trainer
        self.cfg = cfg
        self.backend = backend
        self.epochs = epochs
        # Keys the backend trained for this run and no call has answered yet: not cache hits.
        self.fresh: set[str] = set()

    def budget_key(self, spec: ArchSpec) -> str | None:
        return None if penalty(spec, self.cfg) is not None else self.trainer.key(spec, self.epochs)

    def prefetch(self, specs: Sequence[ArchSpec]) -> None:
        if self.backend is None:
            return
        todo = {
            key: spec
            for spec in specs
            if (key := self.trainer.key(spec, self.epochs)) not in self.fresh
            and self.trainer.cached(spec, self.epochs) is None
        }
        if not todo:
            return
        # The candidates are not the children's (a member is an ArchSpec): one row each.
        trained = self.backend.evaluate_chunks(
            np.zeros(1, np.float32),
            None,
            [[spec.to_dict(), self.epochs] for spec in todo.values()],
        )
        # Into this process's cache as well: a worker on another node has a cache of its own.
        for record in trained:
            self.trainer.store(ChildRecord(**record))
            self.fresh.add(record["key"])

    def _train(self, spec: ArchSpec) -> R1Result:
        record, hit = self.trainer.train(spec, self.epochs)
        if record.key in self.fresh:
            self.fresh.discard(record.key)
            hit = False
        return R1Result(record.r1, record.key, hit, record.overfits, len(record.val_total))

    def __call__(self, spec: ArchSpec) -> Evaluation:
        return score(spec, self.cfg, self._train)
