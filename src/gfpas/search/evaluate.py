"""Reward of a decoded child: penalties for the ones that cannot or may not be trained, else
R = R1 − λ(R1)·R2 from its (cached) training."""

from __future__ import annotations

from dataclasses import asdict, dataclass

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


class ChildEvaluator:
    def __init__(self, trainer: ChildTrainer, cfg: RewardConfig) -> None:
        self.trainer = trainer
        self.cfg = cfg

    def __call__(self, spec: ArchSpec) -> Evaluation:
        arch = spec.canonical()
        try:
            r2 = parameter_count(spec)
        except ArchitectureError:
            return Evaluation(
                arch, "collapsed", rewards.collapse_penalty(self.cfg), None, None, False, None
            )
        if rewards.over_budget(self.cfg, r2):
            return Evaluation(
                arch, "over_budget", rewards.budget_penalty(self.cfg, r2), None, r2, False, None
            )
        record, hit = self.trainer.train(spec)
        value = rewards.reward(self.cfg, record.r1, r2)
        return Evaluation(arch, "trained", value, record.r1, r2, hit, record.key)
