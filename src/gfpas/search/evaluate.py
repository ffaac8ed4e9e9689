"""Reward of a decoded child: penalties for the ones that cannot or may not be trained, else
R = R1 − λ(R1)·R2 from its R1. The search loops call an :class:`Evaluator`; R1 comes from a
(cached) training (:class:`ChildEvaluator`) or from the benchmark's surrogate
(:mod:`gfpas.search.surrogate`), so both go through the same penalties and reward."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Protocol

from gfpas.models.arch import ArchSpec
from gfpas.models.builder import ArchitectureError, parameter_count
from gfpas.search import reward as rewards
from gfpas.search.children import ChildTrainer
from gfpas.search.reward import RewardConfig


@dataclass(frozen=True)
class Evaluation:
    arch: str
    # trained | over_budget | collapsed
    status: str
    reward: float
    r1: float | None
    r2: int | None
    cache_hit: bool
    # The child's cache key; None for children that were not trained.
    key: str | None

    def to_json(self) -> dict:
        return asdict(self)


class Evaluator(Protocol):
    def __call__(self, spec: ArchSpec) -> Evaluation: ...


# A child's R1 → (R1, its key, whether it was known before: a cache hit).
R1Source = Callable[[ArchSpec], tuple[float, str, bool]]


def score(spec: ArchSpec, cfg: RewardConfig, r1_of: R1Source) -> Evaluation:
    """The child's penalty if it collapses or is over the parameter budget (`r1_of` is not
    called), else its reward from `r1_of`."""
    arch = spec.canonical()
    try:
        r2 = parameter_count(spec)
    except ArchitectureError:
        return Evaluation(arch, "collapsed", rewards.collapse_penalty(cfg), None, None, False, None)
    if rewards.over_budget(cfg, r2):
        return Evaluation(
            arch, "over_budget", rewards.budget_penalty(cfg, r2), None, r2, False, None
        )
    r1, key, hit = r1_of(spec)
    return Evaluation(arch, "trained", rewards.reward(cfg, r1, r2), r1, r2, hit, key)


class ChildEvaluator:
    def __init__(self, trainer: ChildTrainer, cfg: RewardConfig) -> None:
        self.trainer = trainer
        self.cfg = cfg

    def _train(self, spec: ArchSpec) -> tuple[float, str, bool]:
        record, hit = self.trainer.train(spec)
        return record.r1, record.key, hit

    def __call__(self, spec: ArchSpec) -> Evaluation:
        return score(spec, self.cfg, self._train)
