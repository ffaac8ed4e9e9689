"""A successive-halving screen in front of the children's full training (task.halving;
beyond the paper).

Every new child first trains a few epochs (the screen). It is promoted to its full training
only if its screened R1 is among the best `keep` of the screened R1s of the run so far,
itself included: the promotion rule of one rung of asynchronous successive halving (ASHA,
Li et al. 2020), which decides each child when it comes, so that the one-child-per-step
strategies (random search, evolution) can use it as the ES uses it. A child not promoted is
scored with its screened R1 (status `screened`): it ranks among the ES's perturbations and in
evolution's population, but it is never the search's best child. The budget still counts
distinct children; a child's epochs are its screen's plus, if promoted, its full training's
(trained again from the start, so its record is the full training any search shares), which
is what the report's comparison at equal child-epochs counts.

The decisions are kept in order in a journal (written atomically after each), so a resumed
search, redoing the steps since its checkpoint, gets the same answers for the children it
meets again and decides the later ones against the same screened R1s.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from collections.abc import Sequence
from pathlib import Path

from gfpas.atomic import atomic_write_text
from gfpas.models.arch import ArchSpec
from gfpas.search.evaluate import ChildEvaluator, Evaluation, penalty

log = logging.getLogger(__name__)


def promoted(screened_r1: float, earlier: Sequence[float], keep: float) -> bool:
    """Whether a child whose screened R1 is `screened_r1` is among the best `keep` of the
    screened R1s `earlier` and its own: fewer than keep·(n + 1) of the n earlier ones are
    better (the first child always is)."""
    better = sum(r1 > screened_r1 for r1 in earlier)
    return better < keep * (len(earlier) + 1)


class HalvingEvaluator:
    """The search's Evaluator with a screen: `screen` trains the children the screen's
    epochs, `full` trains them in full; both use the same trainer and backend."""

    def __init__(
        self, screen: ChildEvaluator, full: ChildEvaluator, keep: float, journal: Path
    ) -> None:
        self.screen = screen
        self.full = full
        self.keep = keep
        self.journal = journal
        # Child (its full training's key) → {"r1": screened R1, "promoted": bool}, in order.
        self.decided: dict[str, dict] = json.loads(journal.read_text()) if journal.exists() else {}
        # This process's screen evaluations, so a child's answer says whether its screen was
        # found in the cache when it was screened (a resumed run reads it from the cache).
        self.screened: dict[str, Evaluation] = {}

    def budget_key(self, spec: ArchSpec) -> str | None:
        return self.full.budget_key(spec)

    def prefetch(self, specs: Sequence[ArchSpec]) -> None:
        """Screen these children at once (on the backend's workers, if any), decide them in
        order, and train the promoted ones in full at once."""
        todo = [
            spec
            for spec in specs
            if (key := self.budget_key(spec)) is not None and key not in self.decided
        ]
        self.screen.prefetch(todo)
        self.full.prefetch([spec for spec in todo if self._decide(spec)])

    def _decide(self, spec: ArchSpec) -> bool:
        key = self.full.trainer.key(spec)
        if key in self.decided:
            return self.decided[key]["promoted"]
        screened = self._screened(spec)
        earlier = [decision["r1"] for decision in self.decided.values()]
        decision = promoted(screened.r1, earlier, self.keep)
        self.decided[key] = {"r1": screened.r1, "promoted": decision}
        atomic_write_text(self.journal, json.dumps(self.decided))
        log.info(
            "halving: child %s screened R1 %.5f, %d of %d screened children better: %s",
            screened.arch,
            screened.r1,
            sum(r1 > screened.r1 for r1 in earlier),
            len(earlier),
            "promoted to its full training" if decision else "not promoted",
        )
        return decision

    def _screened(self, spec: ArchSpec) -> Evaluation:
        key = self.full.trainer.key(spec)
        if key not in self.screened:
            self.screened[key] = self.screen(spec)
        return self.screened[key]

    def __call__(self, spec: ArchSpec) -> Evaluation:
        penalised = penalty(spec, self.full.cfg)
        if penalised is not None:
            return penalised
        decision = self._decide(spec)
        screened = self._screened(spec)
        # Identified by its full training's key, promoted or not: the budget counts children.
        if not decision:
            return dataclasses.replace(screened, status="screened", key=self.full.trainer.key(spec))
        full = self.full(spec)
        return dataclasses.replace(
            full,
            cache_hit=full.cache_hit and screened.cache_hit,
            epochs=(full.epochs or 0) + (screened.epochs or 0),
        )
