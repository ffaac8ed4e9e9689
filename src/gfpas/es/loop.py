"""The one optimisation loop: ask, evaluate, tell, log, checkpoint; resumes from the last
checkpoint. es_bench, adaptation and architecture search all run it; what each adds (the
centre's drive and the lifetime's counters, depth growth and the child budget, the metrics it
logs) comes in through :class:`Hooks`.

One iteration, top to bottom:

1. ``hooks.before_step(state)``, then the iteration budget: stop here? (adaptation drives the
   centre policy first, stops once it has converged, and may take the last step back.)
2. ``optimizer.ask``, then ``hooks.shape`` (search widens or narrows the perturbation).
3. ``evaluate(state, population)``: a value per member and a payload beside them (the episodes
   driven, the children trained), or None when the evaluation found its budget spent: the
   partial population is not told, and the run stops.
4. ``optimizer.tell``, then ``hooks.after_step``: log, account, decide whether to stop.
5. Checkpoint (``hooks.save_now`` and the checkpointer's period allowing), progress.

A stopped run is saved once more, marked finished, with the hooks' extra state; a finished
checkpoint resumed returns at once. For the same seed, a resumed run produces the same iterates
as an uninterrupted one.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from gfpas.es.backends import EvaluationBackend, Objective
from gfpas.es.checkpoint import Checkpointer
from gfpas.es.engine import GradientFreeOptimizer, Population, StepInfo
from gfpas.es.state import ESState
from gfpas.progress import ProgressLine

log = logging.getLogger(__name__)

# The key of ESState.extra that marks a run which has stopped.
FINISHED = "finished"


@dataclass(frozen=True)
class Evaluated:
    """What an evaluation of a population returns: a value per member (maximised) and
    whatever the caller's hooks want to see of it (episodes, children)."""

    values: np.ndarray
    payload: Any = None


# (state after ask, population) -> its evaluation, or None: the budget ran out inside it.
BatchObjective = Callable[[ESState, Population], Evaluated | None]


class Hooks:
    """What a use of the loop adds to it; every default adds nothing.

    `total` and `desc` are the progress line's; `position` is where a state stands on it
    (iterations by default; search counts child trainings).
    """

    total: int = 0
    desc: str = "es"

    def restore(self, state: ESState) -> None:
        """Take up the state this run starts from (fresh or resumed): read ``state.extra``."""

    def extra(self) -> dict[str, Any]:
        """What to keep in the checkpoint beside the optimizer's state."""
        return {}

    def before_step(self, state: ESState) -> tuple[ESState, bool]:
        """Called at the top of every iteration: the state the iteration goes on from (the
        hooks may take the last step back) and whether to stop here (True: it is the run's
        final state)."""
        return state, False

    def shape(self, population: Population) -> Population:
        """The population as it will be evaluated and told."""
        return population

    def after_step(
        self, state: ESState, info: StepInfo, evaluated: Evaluated, previous: np.ndarray
    ) -> bool:
        """Called after each update (`previous`: the iterate before it): True stops the run."""
        return False

    def on_stop(self, state: ESState) -> None:
        """Called once when the run stops, before its final checkpoint."""

    def save_now(self, state: ESState) -> bool:
        """Whether this step's checkpoint is worth writing (the checkpointer's period aside)."""
        return True

    def position(self, state: ESState) -> int:
        return state.iteration

    def progress_fields(self, state: ESState, info: StepInfo) -> dict[str, float | int | str]:
        return {"mean": info.mean_value, "best": info.best_value}


def run(
    optimizer: GradientFreeOptimizer,
    evaluate: BatchObjective,
    theta0: np.ndarray,
    seed: int,
    hooks: Hooks,
    iterations: int | None = None,
    checkpointer: Checkpointer | None = None,
    progress_every_s: float = 5.0,
) -> ESState:
    """Run until the hooks stop it or `iterations` updates are done (None: the hooks alone
    decide), continuing a checkpointed run if one exists."""
    state = checkpointer.load() if checkpointer else None
    if state is None:
        state = optimizer.init(theta0, seed)
    else:
        if state.dim != np.size(theta0):
            raise ValueError(
                f"checkpoint {checkpointer.path} holds {state.dim} parameters but this run has "
                f"{np.size(theta0)}: delete it or point the run at another checkpoint directory"
            )
        log.info("resuming from %s at iteration %d", checkpointer.path, state.iteration)
    hooks.restore(state)
    if state.extra.get(FINISHED):
        return state
    progress = ProgressLine(
        hooks.total or iterations or 0,
        hooks.desc,
        every_s=progress_every_s,
        start=hooks.position(state),
    )

    def stop(state: ESState, started: float) -> ESState:
        state = state.replace(wall_time_s=state.wall_time_s + time.perf_counter() - started)
        hooks.on_stop(state)
        state = state.replace(extra={**hooks.extra(), FINISHED: True})
        if checkpointer is not None:
            checkpointer.save(state)
        return state

    while True:
        started = time.perf_counter()
        state, stop_here = hooks.before_step(state)
        if stop_here or (iterations is not None and state.iteration >= iterations):
            return stop(state, started)
        population, state = optimizer.ask(state)
        population = hooks.shape(population)
        evaluated = evaluate(state, population)
        if evaluated is None:
            return stop(state, started)
        previous = state.theta
        state, info = optimizer.tell(state, population, evaluated.values)
        state = state.replace(wall_time_s=state.wall_time_s + time.perf_counter() - started)
        # The hooks log before the checkpoint: a kill in between re-logs an iteration rather
        # than losing it.
        finished = hooks.after_step(state, info, evaluated, previous)
        state = state.replace(extra=hooks.extra())
        if finished:
            return stop(state, time.perf_counter())
        if checkpointer is not None and hooks.save_now(state) and checkpointer.due(state):
            checkpointer.save(state)
        progress.update(hooks.position(state), **hooks.progress_fields(state, info))


class _PlainHooks(Hooks):
    def __init__(self, on_step: Callable[[ESState, StepInfo], None] | None) -> None:
        self.on_step = on_step

    def after_step(self, state, info, evaluated, previous) -> bool:
        if self.on_step is not None:
            self.on_step(state, info)
        return False


def optimize(
    optimizer: GradientFreeOptimizer,
    objective: Objective,
    theta0: np.ndarray,
    iterations: int,
    seed: int,
    backend: EvaluationBackend,
    checkpointer: Checkpointer | None = None,
    on_step: Callable[[ESState, StepInfo], None] | None = None,
    progress_every_s: float = 5.0,
) -> ESState:
    """:func:`run` for a plain objective F(θ, seed) evaluated member by member on `backend`,
    for `iterations` updates; `on_step(state, info)` after each (es_bench logs there)."""

    def evaluate(state: ESState, population: Population) -> Evaluated:
        return Evaluated(backend.evaluate(objective, population))

    return run(
        optimizer,
        evaluate,
        theta0,
        seed,
        _PlainHooks(on_step),
        iterations=iterations,
        checkpointer=checkpointer,
        progress_every_s=progress_every_s,
    )
