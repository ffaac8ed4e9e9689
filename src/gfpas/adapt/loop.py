"""The adaptation loop: drive the centre policy, take the last step back if it made the centre
worse (the safeguard), perturb its weights, drive every perturbed policy, tell the optimizer
each one's reward %, count everything, checkpoint, until the centre converges or the budget is
spent.

The loop names no metric: it hands records (`CentreDriven`, `AdaptStep`, `AdaptStopped`) to
the caller's `observe`, and task=adapt turns them into MLflow metrics."""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gfpas.adapt.config import Comparison, SafeguardConfig
from gfpas.adapt.lifetime import ConvergenceConfig, Lifetime, averaged_reward, has_converged
from gfpas.adapt.rollouts import EpisodeJob
from gfpas.es import loop as es_loop
from gfpas.es.backends import EvaluationBackend
from gfpas.es.checkpoint import Checkpointer
from gfpas.es.engine import GradientFreeOptimizer, Population, StepInfo
from gfpas.es.loop import Evaluated
from gfpas.es.state import ESState

log = logging.getLogger(__name__)

_DOMAIN_CODES = {"source": 0, "target": 1}


def episode_jobs(member_seed: int, reward_on: Sequence[str], episodes: int) -> list[EpisodeJob]:
    """The episodes a member drives: `episodes` per reward domain, seeded by the member's
    evaluation seed (both members of an antithetic pair share it: common random numbers)."""
    return [
        EpisodeJob(
            domain,
            int(
                np.random.SeedSequence([member_seed, e, _DOMAIN_CODES[domain]]).generate_state(1)[0]
            ),
        )
        for e in range(episodes)
        for domain in reward_on
    ]


def centre_jobs(seed: int, reward_on: Sequence[str], episodes: int) -> list[EpisodeJob]:
    """The fixed episodes the centre policy drives at every iteration (same seeds each time,
    apart from the members' seeds), so its reward % is a curve over iterations, not noise."""
    return episode_jobs(
        int(np.random.SeedSequence([seed, 0xCE27]).generate_state(1)[0]), reward_on, episodes
    )


def paired_jobs(
    seed: int, iteration: int, reward_on: Sequence[str], episodes: int
) -> list[EpisodeJob]:
    """The fresh episodes on which the paired safeguard drives iteration `iteration`'s centre
    and the centre kept before it: new seeds each iteration, the same for both."""
    return episode_jobs(
        int(np.random.SeedSequence([seed, 0x5AFE, iteration]).generate_state(1)[0]),
        reward_on,
        episodes,
    )


@dataclass(frozen=True)
class AdaptPlan:
    reward_on: tuple[str, ...]
    episodes_per_member: int
    centre_episodes: int
    iterations: int
    convergence: ConvergenceConfig
    stop_at_convergence: bool
    safeguard: SafeguardConfig


@dataclass(frozen=True)
class CentreDriven:
    """The centre policy's drive at the top of iteration `iteration` (the iterate before that
    iteration's update; iteration 0: the starting policy), and what the safeguard made of it:
    `undone` when it took the step back to the centre kept before, whose reward % is
    `kept_reward_pct` (the driven one's when kept), and the step scale from here on. With the
    paired safeguard, `paired_margin_pct` is the centre's reward % minus the kept centre's on
    this iteration's fresh episodes, and `paired_error_pct` that mean difference's standard
    error over the episodes (both NaN where nothing was compared)."""

    iteration: int
    reward_pct: float
    kept_reward_pct: float
    undone: bool
    step_scale: float
    lifetime: Lifetime
    paired_margin_pct: float = float("nan")
    paired_error_pct: float = float("nan")


@dataclass(frozen=True)
class AdaptStep:
    """One update: the optimizer's state and step, the members' reward %, and the lifetime
    after their episodes, whose `lifetime.episode_rewards[first_episode:]` are this step's."""

    state: ESState
    info: StepInfo
    member_rewards_pct: np.ndarray
    averaged_reward_pct: float
    centre_step_rms: float
    lifetime: Lifetime
    first_episode: int


@dataclass(frozen=True)
class AdaptStopped:
    """The run stopped; the last centre drive (after the budget) had no update of its own."""

    state: ESState
    lifetime: Lifetime


AdaptRecord = CentreDriven | AdaptStep | AdaptStopped


def _ignore(record: AdaptRecord) -> None:
    pass


def adapt(
    optimizer: GradientFreeOptimizer,
    dim: int,
    backend: EvaluationBackend,
    plan: AdaptPlan,
    seed: int,
    checkpointer: Checkpointer,
    progress_every_s: float = 5.0,
    observe: Callable[[AdaptRecord], None] = _ignore,
) -> tuple[ESState, Lifetime]:
    """Adapt until the centre converges or the iteration budget is spent.

    Each iteration first drives the centre (the current iterate) on the fixed centre
    episodes: its reward % is the adaptation curve and the convergence test. Where
    `plan.safeguard` finds it worse (by default: than the centre kept last, both driven on the
    same fresh episodes), the iterate goes back to the centre kept last, at a shorter step.
    Then the 2K perturbed policies drive their episodes and the optimizer steps. Every episode
    of the centre (fixed and fresh) and of every member counts toward the lifetime's crashes
    and lane violations. The state returned holds the kept centre.

    The optimizer's vector (`dim` numbers, starting at zero) is the policy's offset from its
    start in the parameterisation's units; `backend`'s chunk evaluator (a DrivingEvaluator)
    turns a vector into weights and drives the episodes each member is given. Every drive and
    update is handed to `observe` as it happens (before the checkpoint that follows it).
    """
    hooks = _AdaptHooks(backend, plan, seed, observe)

    def drive_members(state: ESState, population: Population) -> Evaluated:
        jobs = [
            episode_jobs(int(s), plan.reward_on, plan.episodes_per_member) for s in population.seeds
        ]
        episodes = backend.evaluate_chunks(population.center, population, jobs)
        values = np.array([np.mean([e.reward_pct for e in member]) for member in episodes])
        return Evaluated(values, episodes)

    state = es_loop.run(
        optimizer,
        drive_members,
        np.zeros(dim, dtype=np.float32),
        seed,
        hooks,
        iterations=plan.iterations,
        checkpointer=checkpointer,
        progress_every_s=progress_every_s,
    )
    return state, hooks.lifetime


# The optimizer's arrays the safeguard keeps with the centre it kept last (Adam's moments too,
# so a step taken back does not leave its estimate in them), and their ESState.extra keys.
_KEPT_ARRAYS = ("theta", "adam_m", "adam_v")
_KEPT = "kept_"


class _AdaptHooks(es_loop.Hooks):
    """The centre's drive, the safeguard and the convergence test before each step; the
    lifetime's accounting of every episode after it, kept in the checkpoint."""

    desc = "adapt"

    def __init__(
        self,
        backend: EvaluationBackend,
        plan: AdaptPlan,
        seed: int,
        observe: Callable[[AdaptRecord], None],
    ) -> None:
        self.backend = backend
        self.plan = plan
        self.seed = seed
        self.observe = observe
        self.total = plan.iterations
        self.centre = centre_jobs(seed, plan.reward_on, plan.centre_episodes)
        self.lifetime = Lifetime()
        # The reward % of each fixed episode of the centre driven last.
        self.centre_episode_rewards: list[float] = []
        self.paired_margin = float("nan")
        self.paired_error = float("nan")
        self.kept: dict[str, np.ndarray] = {}

    def restore(self, state: ESState) -> None:
        self.lifetime = Lifetime.from_json(state.extra.get("lifetime"))
        self.kept = {
            name: state.extra[_KEPT + name] for name in _KEPT_ARRAYS if _KEPT + name in state.extra
        }

    def extra(self) -> dict:
        return {
            "lifetime": self.lifetime.to_json(),
            **{_KEPT + name: array for name, array in self.kept.items()},
        }

    @property
    def centre_reward(self) -> float:
        """The mean reward % of the centre driven last (NaN before the first drive)."""
        rewards = self.centre_episode_rewards
        return float(np.mean(rewards)) if rewards else float("nan")

    def _drive(self, theta: np.ndarray, jobs: list[EpisodeJob]) -> list[float]:
        """`theta` drives `jobs`, counted in the lifetime as the centre's; each one's reward %.
        One member per episode, so they drive in lockstep and split across workers."""
        driven = self.backend.evaluate_chunks(theta, None, [[job] for job in jobs])
        episodes = [e for member in driven for e in member]
        self.lifetime.add(episodes, centre=True)
        return [e.reward_pct for e in episodes]

    def before_step(self, state: ESState) -> tuple[ESState, bool]:
        self.centre_episode_rewards = self._drive(state.theta, self.centre)
        lifetime = self.lifetime
        if not lifetime.centre_rewards:  # the starting policy (not a resumed run's first drive)
            lifetime.start_centre_episode_rewards = list(self.centre_episode_rewards)
        lifetime.centre_rewards.append(self.centre_reward)
        state, undone = self._safeguard(state)
        # The kept centre's reward: a step taken back (by the paired safeguard, even one that
        # drove the fixed episodes well) does not make the run converge.
        if lifetime.at_convergence is None and has_converged(
            lifetime.kept_rewards[-1], self.plan.convergence
        ):
            lifetime.at_convergence = lifetime.snapshot(state.iteration, state.wall_time_s)
            log.info("converged at iteration %d: %s", state.iteration, lifetime.at_convergence)
        self.observe(
            CentreDriven(
                state.iteration,
                self.centre_reward,
                lifetime.kept_rewards[-1],
                undone,
                state.step_scale,
                lifetime,
                self.paired_margin,
                self.paired_error,
            )
        )
        return state, self.plan.stop_at_convergence and lifetime.at_convergence is not None

    def _safeguard(self, state: ESState) -> tuple[ESState, bool]:
        """Keep the centre just driven, or take the step back to the one kept before it (at
        a shorter step) when it drove worse by more than the tolerance (`_worse`)."""
        guard, lifetime = self.plan.safeguard, self.lifetime
        kept = lifetime.kept_rewards
        self.paired_margin = self.paired_error = float("nan")
        if guard.enabled and kept and self._worse(state):
            lifetime.undone_steps += 1
            kept.append(kept[-1])
            log.info(
                "iteration %d: centre reward %.1f %% (%s): step taken back, step scale %.3g",
                state.iteration,
                self.centre_reward,
                self._judged(),
                state.step_scale * guard.shrink,
            )
            kept_state = {name: array.copy() for name, array in self.kept.items()}
            return state.replace(**kept_state, step_scale=state.step_scale * guard.shrink), True
        if guard.enabled and kept:
            # Said as a step taken back is: a reader of the log sees every decision.
            log.info(
                "iteration %d: centre reward %.1f %% (%s): step kept",
                state.iteration,
                self.centre_reward,
                self._judged(),
            )
        kept.append(self.centre_reward)
        lifetime.kept_centre_episode_rewards = list(self.centre_episode_rewards)
        if guard.enabled:
            self.kept = {
                name: getattr(state, name).copy()
                for name in _KEPT_ARRAYS
                if getattr(state, name) is not None
            }
            state = state.replace(step_scale=min(1.0, state.step_scale * guard.grow))
        return state, False

    def _judged(self) -> str:
        """What the safeguard compared the centre just driven with, and how it drove."""
        if self.plan.safeguard.compare is Comparison.fixed:
            return f"best kept {max(self.lifetime.kept_rewards):.1f} %"
        return (
            f"{self.paired_margin:+.1f} ± {self.paired_error:.1f} points against the kept one "
            "on fresh episodes"
        )

    def _worse(self, state: ESState) -> bool:
        """fixed: below the best kept on the fixed episodes. paired: below the centre kept
        last, both driving this iteration's fresh episodes (counted in the lifetime), by the
        margin (or tolerance) plus `errors` standard errors of the paired differences."""
        guard = self.plan.safeguard
        # What the centre must drive better than its comparison by to be kept (negative: how
        # much worse it may drive).
        threshold = guard.margin - guard.tolerance
        if guard.compare is Comparison.fixed:
            return self.centre_reward < max(self.lifetime.kept_rewards) + threshold
        plan = self.plan
        jobs = paired_jobs(self.seed, state.iteration, plan.reward_on, plan.centre_episodes)
        differences = np.subtract(
            self._drive(state.theta, jobs), self._drive(self.kept["theta"], jobs)
        )
        self.paired_margin = float(np.mean(differences))
        self.paired_error = (
            float(np.std(differences, ddof=1) / np.sqrt(len(differences)))
            if len(differences) > 1
            else 0.0
        )
        bar = threshold + guard.errors * self.paired_error
        if guard.errors > 0:
            # A gain in one episode alone is exactly one standard error (d/n against
            # d/√n/√n): at the bar, not over it, whichever way the floats round.
            # The bar is >= 0 here (margin >= 0, no tolerance), so no gain is never over it.
            return self.paired_margin <= bar or bool(np.isclose(self.paired_margin, bar))
        return self.paired_margin < bar

    def after_step(self, state, info, evaluated, previous) -> bool:
        first = len(self.lifetime.episode_rewards)
        for member in evaluated.payload:
            self.lifetime.add(member)
        values = evaluated.values
        self.observe(
            AdaptStep(
                state,
                info,
                member_rewards_pct=values,
                averaged_reward_pct=averaged_reward(
                    self.lifetime.episode_rewards, self.plan.convergence.window
                ),
                centre_step_rms=float(np.sqrt(np.mean((state.theta - previous) ** 2))),
                lifetime=self.lifetime,
                first_episode=first,
            )
        )
        return False

    def on_stop(self, state: ESState) -> None:
        self.observe(AdaptStopped(state, self.lifetime))

    def progress_fields(self, state, info) -> dict:
        return {
            "centre_reward_pct": self.centre_reward,
            "member_reward_pct": info.mean_value,
            "crashes": self.lifetime.counters.crashes,
        }
