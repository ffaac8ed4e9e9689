"""The optimisation loop: ask, evaluate, tell, log, checkpoint; resumes from the last checkpoint."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import numpy as np

from gfpas.es.backends import EvaluationBackend, Objective
from gfpas.es.checkpoint import Checkpointer
from gfpas.es.engine import GradientFreeOptimizer, StepInfo
from gfpas.es.state import ESState
from gfpas.progress import ProgressLine

log = logging.getLogger(__name__)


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
    """Run until `iterations` iterations are done, continuing a checkpointed run if one exists.

    For the same seed, a resumed run produces the same iterates as an uninterrupted one.
    """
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
    progress = ProgressLine(iterations, "es", every_s=progress_every_s, start=state.iteration)
    while state.iteration < iterations:
        started = time.perf_counter()
        population, state = optimizer.ask(state)
        values = backend.evaluate(objective, population)
        state, info = optimizer.tell(state, population, values)
        state = state.replace(wall_time_s=state.wall_time_s + time.perf_counter() - started)
        # Log before saving: a kill in between re-logs an iteration rather than losing it.
        if on_step is not None:
            on_step(state, info)
        if checkpointer is not None and checkpointer.due(
            state, final=state.iteration == iterations
        ):
            checkpointer.save(state)
        progress.update(state.iteration, mean=info.mean_value, best=info.best_value)
    return state
