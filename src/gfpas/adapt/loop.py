"""The adaptation loop: drive the centre policy, perturb its weights, drive every perturbed
policy, tell the optimizer each one's reward %, count everything, checkpoint, until the centre
converges or the budget is spent."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gfpas.adapt.lifetime import ConvergenceConfig, Lifetime, averaged_reward, has_converged
from gfpas.adapt.policy import Parameterisation
from gfpas.adapt.rollouts import EpisodeJob
from gfpas.driving.rollout import Episode
from gfpas.es.checkpoint import Checkpointer
from gfpas.es.engine import GradientFreeOptimizer
from gfpas.es.state import ESState
from gfpas.progress import ProgressLine
from gfpas.tracking.metrics import es_step_metrics, log_metrics

log = logging.getLogger(__name__)

Rollouts = Callable[[np.ndarray, list[list[EpisodeJob]]], list[list[Episode]]]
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


@dataclass(frozen=True)
class AdaptPlan:
    reward_on: tuple[str, ...]
    episodes_per_member: int
    centre_episodes: int
    iterations: int
    convergence: ConvergenceConfig
    stop_at_convergence: bool


def adapt(
    optimizer: GradientFreeOptimizer,
    parameterisation: Parameterisation,
    rollouts: Rollouts,
    plan: AdaptPlan,
    seed: int,
    checkpointer: Checkpointer,
    progress_every_s: float = 5.0,
) -> tuple[ESState, Lifetime]:
    """Adapt until the centre converges or the iteration budget is spent.

    Each iteration first drives the centre (the current iterate) on the fixed centre
    episodes: its reward % is the adaptation curve and the convergence test. Then the 2K
    perturbed policies drive their episodes and the optimizer steps. Every episode of the
    centre and of every member counts toward the lifetime's crashes and lane violations.
    """
    dim = parameterisation.origin.size
    state = checkpointer.load()
    if state is None:
        state = optimizer.init(np.zeros(dim, dtype=np.float32), seed)
    elif state.dim != dim:
        raise ValueError(
            f"checkpoint {checkpointer.path} holds {state.dim} weights but this policy has "
            f"{dim}: delete it or point the run at another state directory"
        )
    else:
        log.info("resuming adaptation from %s at iteration %d", checkpointer.path, state.iteration)
    lifetime = Lifetime.from_json(state.extra.get("lifetime"))
    if state.extra.get("finished"):
        return state, lifetime
    progress = ProgressLine(
        plan.iterations, "adapt", every_s=progress_every_s, start=state.iteration
    )
    centre = centre_jobs(seed, plan.reward_on, plan.centre_episodes)
    while True:
        started = time.perf_counter()
        # One member per centre episode, so they drive in lockstep and split across workers.
        centre_weights = np.repeat(parameterisation.weights(state.theta)[None], len(centre), 0)
        centre_episodes = [
            e for member in rollouts(centre_weights, [[job] for job in centre]) for e in member
        ]
        centre_reward = float(np.mean([e.reward_pct for e in centre_episodes]))
        lifetime.add(centre_episodes, centre=True)
        lifetime.centre_rewards.append(centre_reward)
        if lifetime.at_convergence is None and has_converged(centre_reward, plan.convergence):
            lifetime.at_convergence = lifetime.snapshot(state.iteration, state.wall_time_s)
            log.info("converged at iteration %d: %s", state.iteration, lifetime.at_convergence)
        done = state.iteration >= plan.iterations or (
            plan.stop_at_convergence and lifetime.at_convergence is not None
        )
        if done:
            state = state.replace(wall_time_s=state.wall_time_s + time.perf_counter() - started)
            _log_centre(lifetime, centre_reward, step=state.iteration)
            _log_counters(lifetime, state.wall_time_s, step=state.iteration)
            state = state.replace(extra={"lifetime": lifetime.to_json(), "finished": True})
            checkpointer.save(state)
            return state, lifetime
        previous = state.theta
        population, state = optimizer.ask(state)
        weights = parameterisation.weights(
            np.stack([population.candidate(j) for j in range(len(population))])
        )
        jobs = [
            episode_jobs(int(s), plan.reward_on, plan.episodes_per_member) for s in population.seeds
        ]
        episodes = rollouts(weights, jobs)
        values = np.array([np.mean([e.reward_pct for e in member]) for member in episodes])
        state, info = optimizer.tell(state, population, values)
        first = len(lifetime.episode_rewards)
        for member in episodes:
            lifetime.add(member)
        state = state.replace(wall_time_s=state.wall_time_s + time.perf_counter() - started)
        _log_centre(lifetime, centre_reward, step=info.iteration)
        _log_iteration(state, info, lifetime, values, first, plan.convergence.window, previous)
        state = state.replace(extra={"lifetime": lifetime.to_json()})
        checkpointer.save(state)
        progress.update(
            state.iteration,
            centre_reward_pct=centre_reward,
            member_reward_pct=float(values.mean()),
            crashes=lifetime.counters.crashes,
        )


def _log_centre(lifetime: Lifetime, reward: float, step: int) -> None:
    # The centre of iteration k is the iterate before update k (iteration 0: the start).
    log_metrics(
        {
            "adapt/centre_reward_pct": reward,
            "adapt/centre_crashes": lifetime.centre_counters.crashes,
        },
        step=step,
    )


def _log_counters(lifetime: Lifetime, wall_time_s: float, step: int) -> None:
    # The last step (the final centre evaluation after the budget) has no update of its own.
    counters = lifetime.counters
    log_metrics(
        {
            "adapt/cumulative_crashes": counters.crashes,
            "adapt/cumulative_lane_violations": counters.lane_violations,
            "adapt/episodes": counters.episodes,
            "adapt/env_steps": counters.steps,
            "adapt/km": counters.km,
            "adapt/driving_time_s": counters.driving_time_s,
            "adapt/wall_time_s": wall_time_s,
        },
        step=step,
    )


def _log_iteration(
    state, info, lifetime: Lifetime, values, first: int, window: int, previous: np.ndarray
) -> None:
    # Logged before the checkpoint: a kill in between re-logs these steps, with equal values.
    log_metrics(
        {
            **es_step_metrics(state, info),
            "adapt/reward_pct": float(values.mean()),
            "adapt/best_member_reward_pct": float(values.max()),
            "adapt/averaged_reward_pct": averaged_reward(lifetime.episode_rewards, window),
            "adapt/centre_step_rms": float(np.sqrt(np.mean((state.theta - previous) ** 2))),
        },
        step=info.iteration,
    )
    _log_counters(lifetime, state.wall_time_s, step=info.iteration)
    for index in range(first, len(lifetime.episode_rewards)):
        log_metrics({"adapt_episode/reward_pct": lifetime.episode_rewards[index]}, step=index)
