"""What a search has seen so far, as plain JSON (it lives in the search's checkpoint): the
children it trained in order of first use, cache hits, the best child, and its decisions. A
data record: the loops hand what it counts to their observer, and the task logs it."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

from gfpas.models.arch import ArchSpec
from gfpas.search.evaluate import Evaluation

log = logging.getLogger(__name__)


@dataclass
class Tally:
    # One entry per child this run trained (or found cached) for the first time: what the
    # budget of child trainings counts.
    trainings: list[dict[str, Any]] = field(default_factory=list)
    cache_hits: int = 0
    best: dict[str, Any] | None = None
    decisions: list[str] = field(default_factory=list)
    # Per iteration (es) or draw (random): the child it scored, as an ArchSpec string.
    iterations: list[dict[str, Any]] = field(default_factory=list)

    @classmethod
    def from_json(cls, data: dict[str, Any] | None) -> Tally:
        return cls(**data) if data else cls()

    def to_json(self) -> dict[str, Any]:
        # Shallow copies: the entries are plain JSON already and never change once recorded,
        # and asdict's deep copy made a search's checkpoints quadratic in its evaluations.
        return {
            "trainings": list(self.trainings),
            "cache_hits": self.cache_hits,
            "best": self.best,
            "decisions": list(self.decisions),
            "iterations": list(self.iterations),
        }

    @property
    def child_epochs(self) -> int:
        """Epochs of all the children this run used (a child found in the cache counts its
        epochs too: the budget is the run's, wherever the child was trained)."""
        return sum(t.get("epochs") or 0 for t in self.trainings)

    @property
    def best_reward(self) -> float:
        return self.best["reward"] if self.best else float("-inf")

    def record(self, spec: ArchSpec, evaluation: Evaluation, step: int) -> bool:
        """Count an evaluation; a child new to this run uses one of its budget of trainings
        (whether it was trained now or found in the shared cache): then True."""
        self.cache_hits += int(evaluation.cache_hit)
        if evaluation.status == "trained" and evaluation.reward > self.best_reward:
            self.best = {**evaluation.to_json(), "spec": spec.to_dict(), "step": step}
        if evaluation.key is not None and all(t["key"] != evaluation.key for t in self.trainings):
            self.trainings.append(evaluation.to_json())
            return True
        return False

    def log_iteration(
        self, step: int, depth: int, evaluation: Evaluation, **details: float
    ) -> None:
        """`details`: what the strategy adds (es: how local its perturbations were)."""
        self.iterations.append(
            {
                "step": step,
                "depth": depth,
                "arch": evaluation.arch,
                "reward": evaluation.reward,
                "status": evaluation.status,
                **details,
            }
        )

    def decide(self, message: str) -> None:
        self.decisions.append(message)
        log.info("search: %s", message)
