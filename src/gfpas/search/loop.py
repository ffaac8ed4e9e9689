"""The search strategies, all resumable and all capped by the same budget of child trainings
(distinct children used by the run): each stops at the first evaluation that finds the budget
used, so every strategy uses exactly `budget.child_trainings` (unless `budget.max_iterations`
stops it first).

es: the controller's weights are optimised by the gradient-free engine. The child starts with
`start_depth` layers; at each depth the controller is optimised until the best reward of the
last `window` iterations no longer beats the best before them by more than `tolerance`; then a
layer is added. Growth stops when a depth's best does not beat the shallower ones' best (the
paper's rule); the rest of the budget is spent at the depth of the best child so far, so that
an ES that settles its depth early is compared with the others at the same budget. `Exploration`
adds (all off by default) a screen of drawn controllers to start from, restarts from new
screens, and elitist jumps to a member that found a new best child.

random: children drawn uniformly from the same space (depth uniform in 1..max depth).

evolution: regularised (aging) evolution (Real et al. 2019) over the decisions that make a
child, its first population drawn as random search draws.

The loops name no metric: each hands `SearchIteration` and `ChildUsed` records to the caller's
`observe` (task=search logs them), and keeps what it saw in its `Tally`.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gfpas.atomic import atomic_write_text
from gfpas.es import loop as es_loop
from gfpas.es.checkpoint import Checkpointer
from gfpas.es.engine import GradientFreeOptimizer, Population, StepInfo
from gfpas.es.loop import Evaluated
from gfpas.es.state import ESState
from gfpas.models.arch import ArchSpec
from gfpas.models.space import SearchSpace
from gfpas.progress import ProgressLine
from gfpas.search import grammar
from gfpas.search.config import EvolutionConfig, LocalityConfig
from gfpas.search.controller import Controller, Decoding
from gfpas.search.evaluate import Evaluation, Evaluator
from gfpas.search.fit import Fit
from gfpas.search.tally import Tally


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
    patience: int = 1


@dataclass(frozen=True)
class Exploration:
    """What the ES adds to the paper's local search (all off: the paper's search).

    screen: before the ES starts, this many controllers are drawn from the paper's
    initialisation, each decoded at a depth drawn uniformly in 1..max depth; the ES starts
    from the controller whose child is best, at that child's depth, and grows from there.
    restarts: with a screen, once growth has stopped and the depth the search went back to
    has converged too, the search starts again from a new screen (its best child kept).
    elitist: when a perturbed controller's child beats every child of the run so far, the
    next iteration starts from that controller instead of the update's.

    A restart sets Adam's moments to zero; the optimizer's iteration count and its gain
    schedules go on (the search's default, SGD with constant gains, has neither).
    """

    screen: int = 0
    restarts: bool = False
    elitist: bool = False


@dataclass(frozen=True)
class SearchIteration:
    """One ES iteration (its centre's child; `es`: the engine's state and step after the
    update) or one random / evolution draw (the child drawn), with the tally after it."""

    step: int
    depth: int
    evaluation: Evaluation
    tally: Tally
    es: tuple[ESState, StepInfo] | None = None


@dataclass(frozen=True)
class ChildUsed:
    """A child new to this run, which used training number `index` of the budget (from 1);
    `child_epochs`: the epochs of the run's children so far, this one's included."""

    index: int
    evaluation: Evaluation
    best_reward: float
    child_epochs: int


SearchRecord = SearchIteration | ChildUsed
Observer = Callable[[SearchRecord], None]


def ignore_records(record: SearchRecord) -> None:
    """An observer that keeps nothing (benchmarks, tests)."""


def _count(
    tally: Tally, spec: ArchSpec, evaluation: Evaluation, step: int, observe: Observer
) -> None:
    if tally.record(spec, evaluation, step):
        observe(ChildUsed(len(tally.trainings), evaluation, tally.best_reward, tally.child_epochs))


def _best(history: list[float | None]) -> float:
    return max((r for r in history if r is not None), default=float("-inf"))


def _converged(history: list[float | None], growth: Growth) -> bool:
    """No better trained child in the last `window` iterations than before them; a depth that
    has trained no child yet (all its children penalised) has not converged."""
    if len(history) <= growth.window or _best(history) == float("-inf"):
        return False
    return _best(history) - _best(history[: -growth.window]) <= growth.tolerance


def es_search(
    controller: Controller,
    optimizer: GradientFreeOptimizer,
    evaluator: Evaluator,
    budget: Budget,
    growth: Growth,
    locality: LocalityConfig,
    seed: int,
    checkpointer: Checkpointer,
    progress_every_s: float,
    observe: Observer = ignore_records,
    exploration: Exploration = Exploration(),
) -> Tally:
    hooks = _SearchHooks(
        controller, evaluator, budget, growth, locality, seed, observe, exploration
    )
    es_loop.run(
        optimizer,
        hooks.evaluate,
        controller.initial_weights(seed),
        seed,
        hooks,
        checkpointer=checkpointer,
        progress_every_s=progress_every_s,
    )
    return hooks.tally


class _SearchHooks(es_loop.Hooks):
    """The controller's population decoded into children and trained, within the budget of
    child trainings; the spread of the perturbations kept local; depth growth after each step;
    the screens, restarts and elitist jumps of `exploration`. All of it lives in the
    checkpoint's extra state, so a resumed search decides as an uninterrupted one."""

    desc = "search"

    def __init__(
        self,
        controller: Controller,
        evaluator: Evaluator,
        budget: Budget,
        growth: Growth,
        locality: LocalityConfig,
        seed: int,
        observe: Observer,
        exploration: Exploration,
    ) -> None:
        self.observe = observe
        self.seed = seed
        self.exploration = exploration
        self.controller = controller
        self.evaluator = evaluator
        self.budget = budget
        self.growth = growth
        self.locality = locality
        self.total = budget.child_trainings
        self.extra_state: dict = {}
        self.tally = Tally()
        # Of the iteration in progress: its centre's evaluation and child, the child trainings
        # used before it, per member how many decisions its perturbation changed, and whether
        # it set an elitist jump.
        self.center: Evaluation | None = None
        self.center_spec: ArchSpec | None = None
        self.used = 0
        self.changed: list[int] = []
        self.jumped = False

    def restore(self, state: ESState) -> None:
        self.extra_state = dict(state.extra) or {
            "depth": self.growth.start_depth,
            "history": [],
            "depth_best": [],
            "growing": True,
            # The multiplier of the optimizer's perturbation size c_k (see LocalityConfig).
            "spread": 1.0,
            "tally": None,
            # Screens done, and whether the next iteration starts with one.
            "screens": 0,
            "screen_next": self.exploration.screen > 0,
        }
        self.tally = Tally.from_json(self.extra_state["tally"])

    def extra(self) -> dict:
        return {**self.extra_state, "tally": self.tally.to_json()}

    def before_step(self, state: ESState) -> tuple[ESState, bool]:
        extra = self.extra_state
        # A screen's children count as this iteration's for save_now.
        self.used = len(self.tally.trainings)
        jump = extra.pop("jump", None)
        if jump is not None:
            state = state.replace(theta=np.asarray(jump, np.float32))
        if extra.get("screen_next") and self.exploration.screen:
            theta = self._screen(state.iteration)
            if theta is None:
                return state, True
            state = state.replace(theta=theta)
            if state.adam_m is not None:
                state = state.replace(
                    adam_m=np.zeros_like(state.adam_m), adam_v=np.zeros_like(state.adam_v)
                )
        return state, False

    def _screen(self, iteration: int) -> np.ndarray | None:
        """Draw `exploration.screen` controllers and their depths, score their children and
        set the search at the best one's depth; its weights, or None when the budget ran out
        inside the screen."""
        extra, tally, controller = self.extra_state, self.tally, self.controller
        number = extra.get("screens", 0)
        rng = np.random.default_rng([self.seed, number])
        drawn = []
        for _ in range(self.exploration.screen):
            depth = int(rng.integers(1, self.growth.max_depth + 1))
            theta = controller.draw_weights(rng)
            # Decoded with the seed the centre decodes with next, so that under sampled
            # decoding the ES's first centre decodes the child it was chosen for.
            drawn.append((theta, depth, controller.decode(theta, depth, seed=iteration)))
        self.evaluator.prefetch(
            _new_within_budget((spec for *_, spec in drawn), tally, self.evaluator, self.budget)
        )
        best: tuple[float, np.ndarray, int] | None = None
        for theta, depth, spec in drawn:
            if len(tally.trainings) >= self.budget.child_trainings:
                tally.decide(
                    f"stop in screen {number + 1}: {len(tally.trainings)} child trainings "
                    f"reach the budget of {self.budget.child_trainings}"
                )
                return None
            evaluation = self.evaluator(spec)
            _count(tally, spec, evaluation, iteration, self.observe)
            if best is None or evaluation.reward > best[0]:
                best = (evaluation.reward, theta, depth)
        if len(tally.trainings) >= self.budget.child_trainings:
            # The ES would score its centre whatever the budget (a new child, when decoding
            # samples), so the search stops with the screen that used the budget.
            tally.decide(
                f"stop after screen {number + 1}: {len(tally.trainings)} child trainings "
                f"reach the budget of {self.budget.child_trainings}"
            )
            return None
        reward, theta, depth = best
        extra.update(
            depth=depth,
            first_depth=depth,
            history=[],
            depth_best=[],
            stale_depths=0,
            growing=True,
            spread=1.0,
            screens=number + 1,
            screen_next=False,
        )
        tally.decide(
            f"screen {number + 1} at iteration {iteration}: the best of "
            f"{self.exploration.screen} drawn controllers decodes a child of reward "
            f"{reward:.5f} at depth {depth}; the ES goes on from it"
        )
        return theta

    def shape(self, population: Population) -> Population:
        # tell() estimates with population.c, so the estimate stays that of the perturbations
        # actually made.
        return dataclasses.replace(population, c=population.c * self.extra_state["spread"])

    def evaluate(self, state: ESState, population: Population) -> Evaluated | None:
        """The centre's child and each member's, trained (or found in the cache); None when
        the budget runs out inside the population, which is then not told."""
        controller, tally, depth = self.controller, self.tally, self.extra_state["depth"]
        best_before = tally.best_reward

        sampled = controller.cfg.decoding is Decoding.sample
        self.center_spec, center_made = controller.decode_decisions(
            state.theta, depth, seed=state.iteration
        )
        # A member's perturbation changed its child if the centre decodes another child with
        # the member's seed (greedy: the centre's child, whatever the seed).
        unperturbed = {state.iteration: center_made}
        members: list[tuple[ArchSpec, int]] = []
        for j in range(len(population)):
            seed_j = int(population.seeds[j]) if sampled else state.iteration
            spec, made = controller.decode_decisions(population.candidate(j), depth, seed=seed_j)
            if seed_j not in unperturbed:
                unperturbed[seed_j] = controller.decode_decisions(state.theta, depth, seed_j)[1]
            members.append((spec, grammar.changed_decisions(unperturbed[seed_j], made)))
        # The children this pass will train, all at once where the evaluator has workers.
        specs = [self.center_spec, *(spec for spec, _ in members)]
        self.evaluator.prefetch(
            _new_within_budget(specs, tally, self.evaluator, self.budget, centre_free=True)
        )
        self.center = self.evaluator(self.center_spec)
        _count(tally, self.center_spec, self.center, state.iteration, self.observe)
        evaluations: list[Evaluation] = []
        self.changed = []
        for spec, changed in members:
            if len(tally.trainings) >= self.budget.child_trainings:
                tally.decide(
                    f"stop in iteration {state.iteration}: {len(tally.trainings)} child "
                    f"trainings reach the budget of {self.budget.child_trainings}"
                )
                return None
            self.changed.append(changed)
            evaluation = self.evaluator(spec)
            _count(tally, spec, evaluation, state.iteration, self.observe)
            evaluations.append(evaluation)
        values = np.array([e.reward for e in evaluations])
        leader = int(np.argmax(values))
        self.jumped = (
            self.exploration.elitist
            and evaluations[leader].status == "trained"
            and values[leader] > max(best_before, self.center.reward)
        )
        if self.jumped:
            self.extra_state["jump"] = population.candidate(leader)
        return Evaluated(values, evaluations)

    def after_step(self, state, info, evaluated, previous) -> bool:
        extra, tally, center, changed = self.extra_state, self.tally, self.center, self.changed
        members = len(evaluated.values)
        depth = extra["depth"]
        moved = sum(n > 0 for n in changed)
        widen = moved < self.locality.target * members
        extra["spread"] *= self.locality.factor if widen else 1.0 / self.locality.factor
        trained = [e.reward for e in [center, *evaluated.payload] if e.status == "trained"]
        history = [*extra["history"], max(trained) if trained else None]
        tally.log_iteration(
            info.iteration,
            depth,
            center,
            changed_fraction=moved / members,
            changed_decisions=float(np.mean(changed)),
            one_or_two_changed=sum(1 <= n <= 2 for n in changed) / members,
            # 1: the next iteration starts from the member whose child beat every child.
            elitist_jump=float(self.jumped),
        )
        self.observe(SearchIteration(info.iteration, depth, center, tally, es=(state, info)))
        extra.update(history=history)
        if len(tally.trainings) >= self.budget.child_trainings:
            tally.decide(
                f"stop at iteration {state.iteration}: {len(tally.trainings)} child "
                f"trainings reach the budget of {self.budget.child_trainings}"
            )
            return True
        if state.iteration >= self.budget.max_iterations:
            tally.decide(f"stop: {self.budget.max_iterations} iterations done")
            return True
        if _converged(history, self.growth):
            if extra["growing"]:
                _grow(extra, tally, self.growth, state.iteration)
            elif self.exploration.restarts and self.exploration.screen:
                extra.update(screen_next=True)
                tally.decide(
                    f"depth {depth} converged again at iteration {state.iteration}: "
                    f"start again from a new screen"
                )
        return False

    def save_now(self, state: ESState) -> bool:
        # As random search's (see _child_per_step): after an iteration that used a new child,
        # and at the end; a resumed search redoes the iterations since, deciding the same.
        return len(self.tally.trainings) > self.used

    def position(self, state: ESState) -> int:
        return len(self.tally.trainings)

    def progress_fields(self, state, info) -> dict:
        return {
            "reward": self.center.reward,
            "best": self.tally.best_reward,
            "depth": self.extra_state["depth"],
        }


def _grow(extra: dict, tally: Tally, growth: Growth, iteration: int) -> None:
    depth, best_here = extra["depth"], _best(extra["history"])
    best_before = max(extra["depth_best"], default=float("-inf"))
    extra["depth_best"] = [*extra["depth_best"], best_here]
    message = f"depth {depth} converged at iteration {iteration} with best reward {best_here:.5f}"
    # The depth this growth started from: a screen's, or start_depth.
    first_depth = extra.get("first_depth", growth.start_depth)
    best_depth = first_depth + int(np.argmax(extra["depth_best"]))
    rest = f"stop growing; the rest of the budget at depth {best_depth}"
    improved = best_here > best_before + growth.tolerance
    # Depths in a row that did not beat the shallower best (checkpoints from before
    # `patience` lack the count: none).
    stale = 0 if improved else extra.get("stale_depths", 0) + 1
    extra["stale_depths"] = stale
    # The paper's overfitting check ends the growth: a deeper child would fit the training
    # frames better still. The depth's best child is found by its reward among the run's
    # trainings (each child's reward is its own evaluation's, so equal rewards are that child).
    overfits = any(
        t["status"] == "trained" and t["reward"] == best_here and t.get("overfits")
        for t in tally.trainings
    )
    if overfits:
        extra.update(growing=False, depth=best_depth, history=[])
        tally.decide(
            f"{message}; its best child overfits (its training loss fell from the first epoch "
            f"to the last, its validation loss did not): {rest}"
        )
    elif stale >= growth.patience:
        extra.update(growing=False, depth=best_depth, history=[])
        tally.decide(
            f"{message}; no better than the shallower best {best_before:.5f}"
            f"{'' if stale == 1 else f' ({stale} depths in a row)'}: {rest}"
        )
    elif depth >= growth.max_depth:
        extra.update(growing=False, history=[])
        tally.decide(f"{message}; the space allows no deeper network: {rest}")
    else:
        extra.update(depth=depth + 1, history=[])
        worse = f" (no better than {best_before:.5f}: {stale} of {growth.patience})"
        worse = "" if improved else worse
        tally.decide(f"{message}{worse}; grow to {depth + 1} layers")


def _random_child(
    space: SearchSpace, max_depth: int, rng: np.random.Generator, fit: Fit | None
) -> tuple[ArchSpec, grammar.Decisions]:
    depth = int(rng.integers(1, max_depth + 1))
    choose, decisions = grammar.recording(grammar.uniform_chooser(rng))
    return grammar.decode(space, depth, choose, fit), decisions


def random_search(
    space: SearchSpace,
    evaluator: Evaluator,
    budget: Budget,
    max_depth: int,
    seed: int,
    state_dir: Path,
    progress_every_s: float,
    observe: Observer = ignore_records,
    lookahead: int = 0,
    fit: Fit | None = None,
) -> Tally:
    """One child per step. `budget.max_iterations` caps the draws, so a space where most
    children are penalised (never trained) still ends. `lookahead` >= 1: the next that many
    draws are made ahead and their new children prefetched (trained on the evaluator's
    workers, at once); 0 (no workers): none. The search decides the same either way."""

    def propose(
        rng: np.random.Generator, population: list[dict]
    ) -> tuple[ArchSpec, grammar.Decisions]:
        return _random_child(space, max_depth, rng, fit)

    return _child_per_step(
        "random search",
        propose,
        0,
        lambda population: lookahead,
        evaluator,
        budget,
        seed,
        state_dir / "random_state.json",
        progress_every_s,
        observe,
    )


# (rng, population: the `keep` latest {"decisions", "reward"}, oldest first) → the next child.
Proposal = Callable[[np.random.Generator, list[dict]], tuple[ArchSpec, grammar.Decisions]]
# population → how many of the next proposals depend on no result yet (may be drawn ahead).
Ahead = Callable[[list[dict]], int]


def _child_per_step(
    name: str,
    propose: Proposal,
    keep: int,
    ahead: Ahead,
    evaluator: Evaluator,
    budget: Budget,
    seed: int,
    path: Path,
    progress_every_s: float,
    observe: Observer,
) -> Tally:
    """The loop of random search and evolution: propose a child, evaluate it, keep it; the
    proposals `ahead` allows are drawn ahead and their new children prefetched."""
    if path.exists():
        saved = json.loads(path.read_text())
    else:
        rng = np.random.Generator(np.random.PCG64(seed))
        saved = {"step": 0, "rng_state": rng.bit_generator.state, "population": [], "tally": None}
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = saved["rng_state"]
    tally = Tally.from_json(saved["tally"])
    population: list[dict] = saved["population"]
    step = saved["step"]
    progress = ProgressLine(
        budget.child_trainings, name, every_s=progress_every_s, start=len(tally.trainings)
    )
    drawn_ahead = step  # the steps before this one were prefetched
    while len(tally.trainings) < budget.child_trainings and step < budget.max_iterations:
        if step >= drawn_ahead:
            drawn_ahead = step + _prefetch_ahead(
                propose, rng, population, ahead(population), evaluator, budget, step, tally
            )
        spec, decisions = propose(rng, population)
        evaluation = evaluator(spec)
        used = len(tally.trainings)
        _count(tally, spec, evaluation, step, observe)
        if keep:
            population = [*population, {"decisions": decisions, "reward": evaluation.reward}]
            population = population[-keep:]
        tally.log_iteration(step, len(decisions), evaluation)
        observe(SearchIteration(step, len(decisions), evaluation, tally))
        step += 1
        # Saved after a step that used a new child, and at the end. A resumed search redoes
        # the steps since its checkpoint, with the same draws and from the child cache, so it
        # decides the same; saving after each free step (a penalised or a known child, most
        # steps in Table 1's space) made the checkpoints the cost of a surrogate search.
        done = len(tally.trainings) >= budget.child_trainings or step >= budget.max_iterations
        if len(tally.trainings) > used or done:
            saved = {
                "step": step,
                "rng_state": rng.bit_generator.state,
                "population": population,
                "tally": tally.to_json(),
            }
            atomic_write_text(path, json.dumps(saved))
        progress.update(len(tally.trainings), best=tally.best_reward)
    return tally


def _prefetch_ahead(
    propose: Proposal,
    rng: np.random.Generator,
    population: list[dict],
    count: int,
    evaluator: Evaluator,
    budget: Budget,
    step: int,
    tally: Tally,
) -> int:
    """Draw the next `count` proposals (on a copy of the generator: the loop draws them again,
    the same) as the loop will reach them within its budget and draw cap, and prefetch the new
    children among them. Returns how many were drawn. One alone is prefetched too, so that it
    trains on a worker, not in this process (the driver of a cluster, which need not have a
    worker's resources)."""
    if count < 1:
        return 0
    copy = np.random.Generator(np.random.PCG64())
    copy.bit_generator.state = rng.bit_generator.state
    drawn = min(count, budget.max_iterations - step)
    proposals = (propose(copy, population)[0] for _ in range(drawn))
    evaluator.prefetch(_new_within_budget(proposals, tally, evaluator, budget))
    return drawn


def _new_within_budget(
    specs: Iterable[ArchSpec],
    tally: Tally,
    evaluator: Evaluator,
    budget: Budget,
    centre_free: bool = False,
) -> list[ArchSpec]:
    """The children new to this run that a pass over `specs` uses before the budget stops
    it, counted as the loops count them: a child is reached only while budget is left (the
    first always, with `centre_free`: the ES scores its centre whatever the budget);
    penalised and already-used children use none."""
    known = {training["key"] for training in tally.trainings}
    new: dict[str, ArchSpec] = {}
    for index, spec in enumerate(specs):
        if (index > 0 or not centre_free) and len(known) + len(new) >= budget.child_trainings:
            break
        key = evaluator.budget_key(spec)
        if key is not None and key not in known:
            new.setdefault(key, spec)
    return list(new.values())


def mutate(
    space: SearchSpace,
    decisions: grammar.Decisions,
    max_depth: int,
    rng: np.random.Generator,
    fit: Fit | None = None,
) -> tuple[ArchSpec, grammar.Decisions]:
    """A child one decision away from the child `decisions` make: one of its decisions (a
    layer's type or a hyper-parameter) set to another option, or its depth moved by one (a
    last layer drawn uniformly, or the last layer dropped), each equally likely. Decisions that
    the change makes impossible (conv layers after a layer turned fc) are drawn uniformly.
    A change the grammar undoes (a type it does not allow there) is drawn again, up to 100
    times (a space may hold a single child). With `fit`, a changed option after which the
    child cannot train is replaced as one the grammar no longer allows."""
    child = _change_one(space, decisions, max_depth, rng, fit)
    for _ in range(99):
        if child[1] != decisions:
            break
        child = _change_one(space, decisions, max_depth, rng, fit)
    return child


def _change_one(
    space: SearchSpace,
    decisions: grammar.Decisions,
    max_depth: int,
    rng: np.random.Generator,
    fit: Fit | None,
) -> tuple[ArchSpec, grammar.Decisions]:
    sizes = grammar.heads(space)
    choices = [(layer, head) for layer, made in enumerate(decisions) for head in made]
    choices = [(layer, head) for layer, head in choices if sizes[head] > 1]
    depth = len(decisions)
    edited = [dict(made) for made in decisions]
    pick = int(rng.integers(len(choices) + 1))
    if pick == len(choices):
        depths = [d for d in (depth - 1, depth + 1) if 1 <= d <= max_depth]
        depth = int(rng.choice(depths)) if depths else depth
    else:
        layer, head = choices[pick]
        others = [i for i in range(sizes[head]) if i != decisions[layer][head]]
        edited[layer][head] = int(rng.choice(others))
    choose, made = grammar.recording(grammar.replaying(edited[:depth], rng))
    return grammar.decode(space, depth, choose, fit), made


def evolution_search(
    space: SearchSpace,
    evaluator: Evaluator,
    budget: Budget,
    max_depth: int,
    cfg: EvolutionConfig,
    seed: int,
    state_dir: Path,
    progress_every_s: float,
    observe: Observer = ignore_records,
    lookahead: int = 0,
    fit: Fit | None = None,
) -> Tally:
    """Aging evolution, one child per step; `budget.max_iterations` caps the steps (penalised
    children and children found again included), as it caps random search's draws. The first
    population's random draws depend on no result: up to `lookahead` of them are drawn ahead
    and prefetched, as random search's are; each mutation waits for the children before it,
    and with `lookahead` >= 1 is prefetched alone (so it too trains on the workers)."""

    def propose(
        rng: np.random.Generator, population: list[dict]
    ) -> tuple[ArchSpec, grammar.Decisions]:
        if len(population) < cfg.population:
            return _random_child(space, max_depth, rng, fit)
        drawn = rng.integers(len(population), size=cfg.sample)
        parent = max((population[int(i)] for i in drawn), key=lambda member: member["reward"])
        return mutate(space, parent["decisions"], max_depth, rng, fit)

    return _child_per_step(
        "evolution",
        propose,
        cfg.population,
        lambda population: min(lookahead, max(1, cfg.population - len(population))),
        evaluator,
        budget,
        seed,
        state_dir / "evolution_state.json",
        progress_every_s,
        observe,
    )
