"""The two search strategies, both resumable and both capped by the same budget of child
trainings (distinct children used by the run).

es: the controller's weights are optimised by the gradient-free engine. The child starts with
`start_depth` layers; at each depth the controller is optimised until the best reward of the
last `window` iterations no longer beats the best before them by more than `tolerance`; then a
layer is added. Growth stops when a depth's best does not beat the shallower ones' best.

random: children drawn uniformly from the same space (depth uniform in 1..max depth).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import mlflow
import numpy as np

from gfpas.atomic import atomic_write_text
from gfpas.es.checkpoint import Checkpointer
from gfpas.es.engine import GradientFreeOptimizer
from gfpas.models.arch import ArchSpec
from gfpas.models.space import SearchSpace
from gfpas.progress import ProgressLine
from gfpas.search import grammar
from gfpas.search.controller import Controller, Decoding
from gfpas.search.evaluate import ChildEvaluator
from gfpas.search.tally import Tally
from gfpas.tracking.metrics import es_step_metrics, log_metrics


@dataclass(frozen=True)
class Budget:
    child_trainings: int
    max_iterations: int


@dataclass(frozen=True)
class Growth:
    start_depth: int
    max_depth: int
    window: int
    tolerance: float


def _converged(history: list[float], growth: Growth) -> bool:
    if len(history) <= growth.window:
        return False
    return max(history) - max(history[: -growth.window]) <= growth.tolerance


def es_search(
    controller: Controller,
    optimizer: GradientFreeOptimizer,
    evaluator: ChildEvaluator,
    budget: Budget,
    growth: Growth,
    seed: int,
    checkpointer: Checkpointer,
    progress_every_s: float,
) -> Tally:
    state = checkpointer.load()
    if state is None:
        state = optimizer.init(controller.initial_weights(seed), seed)
        state = state.replace(
            extra={
                "depth": growth.start_depth,
                "history": [],
                "depth_best": [],
                "done": False,
                "tally": None,
            }
        )
    extra = dict(state.extra)
    tally = Tally.from_json(extra["tally"])
    progress = ProgressLine(
        budget.child_trainings, "search", every_s=progress_every_s, start=len(tally.trainings)
    )
    while not extra["done"]:
        depth = extra["depth"]
        population, state = optimizer.ask(state)
        sampled = controller.cfg.decoding is Decoding.sample
        center_spec = controller.decode(state.theta, depth, seed=state.iteration)
        center = evaluator(center_spec)
        tally.record(center_spec, center, state.iteration)
        values = []
        for j in range(len(population)):
            spec = controller.decode(
                population.candidate(j), depth, seed=int(population.seeds[j]) if sampled else 0
            )
            evaluation = evaluator(spec)
            tally.record(spec, evaluation, state.iteration)
            values.append(evaluation.reward)
        state, info = optimizer.tell(state, population, np.asarray(values))
        history = [*extra["history"], max(center.reward, max(values))]
        log_metrics(
            {
                **es_step_metrics(state, info),
                "search_iteration/reward": center.reward,
                "search_iteration/r1": center.r1 if center.r1 is not None else float("nan"),
                "search_iteration/r2": center.r2 if center.r2 is not None else float("nan"),
                "search_iteration/depth": depth,
                "search_iteration/best_reward": tally.best_reward,
                "search_iteration/child_trainings": len(tally.trainings),
                "search_iteration/cache_hits": tally.cache_hits,
            },
            step=info.iteration,
        )
        tally.log_iteration(info.iteration, depth, center)
        _set_arch_tag(center_spec)
        extra.update(history=history)
        if len(tally.trainings) >= budget.child_trainings:
            extra.update(done=True)
            tally.decide(
                f"stop at iteration {state.iteration}: {len(tally.trainings)} child "
                f"trainings reach the budget of {budget.child_trainings}"
            )
        elif state.iteration >= budget.max_iterations:
            extra.update(done=True)
            tally.decide(f"stop: {budget.max_iterations} iterations done")
        elif _converged(history, growth):
            _grow(extra, tally, growth, state.iteration)
        extra["tally"] = tally.to_json()
        state = state.replace(extra=extra)
        checkpointer.save(state)
        progress.update(
            len(tally.trainings), reward=center.reward, best=tally.best_reward, depth=depth
        )
    return tally


def _grow(extra: dict, tally: Tally, growth: Growth, iteration: int) -> None:
    depth, best_here = extra["depth"], max(extra["history"])
    best_before = max(extra["depth_best"], default=float("-inf"))
    extra["depth_best"] = [*extra["depth_best"], best_here]
    message = f"depth {depth} converged at iteration {iteration} with best reward {best_here:.5f}"
    if best_here <= best_before + growth.tolerance:
        extra.update(done=True)
        tally.decide(f"{message}; no better than the shallower best {best_before:.5f}: stop")
    elif depth >= growth.max_depth:
        extra.update(done=True)
        tally.decide(f"{message}; the space allows no deeper network: stop")
    else:
        extra.update(depth=depth + 1, history=[])
        tally.decide(f"{message}; grow to {depth + 1} layers")


def random_search(
    space: SearchSpace,
    evaluator: ChildEvaluator,
    budget: Budget,
    max_depth: int,
    seed: int,
    state_dir: Path,
    progress_every_s: float,
) -> Tally:
    """One child per step. `budget.max_iterations` caps the draws, so a space where most
    children are penalised (never trained) still ends."""
    path = state_dir / "random_state.json"
    if path.exists():
        saved = json.loads(path.read_text())
    else:
        rng = np.random.Generator(np.random.PCG64(seed))
        saved = {"step": 0, "rng_state": rng.bit_generator.state, "tally": None}
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = saved["rng_state"]
    tally = Tally.from_json(saved["tally"])
    step = saved["step"]
    progress = ProgressLine(
        budget.child_trainings,
        "random search",
        every_s=progress_every_s,
        start=len(tally.trainings),
    )
    while len(tally.trainings) < budget.child_trainings and step < budget.max_iterations:
        depth = int(rng.integers(1, max_depth + 1))
        spec = grammar.decode(space, depth, grammar.uniform_chooser(rng))
        evaluation = evaluator(spec)
        tally.record(spec, evaluation, step)
        log_metrics(
            {
                "search_iteration/reward": evaluation.reward,
                "search_iteration/depth": len(spec.conv) + len(spec.fc),
                "search_iteration/best_reward": tally.best_reward,
                "search_iteration/child_trainings": len(tally.trainings),
                "search_iteration/cache_hits": tally.cache_hits,
            },
            step=step,
        )
        tally.log_iteration(step, depth, evaluation)
        step += 1
        saved = {"step": step, "rng_state": rng.bit_generator.state, "tally": tally.to_json()}
        atomic_write_text(path, json.dumps(saved))
        progress.update(len(tally.trainings), best=tally.best_reward)
    return tally


def _set_arch_tag(spec: ArchSpec) -> None:
    if mlflow.active_run() is not None:
        mlflow.set_tag("gfpas.search.current_arch", spec.canonical())
