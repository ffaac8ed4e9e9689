"""The adaptation loop: perturb the policy's weights, drive every perturbed policy, tell the
optimizer each one's reward %, count everything, checkpoint, until convergence or budget."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gfpas.adapt.lifetime import ConvergenceConfig, Lifetime, averaged_reward, has_converged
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


@dataclass(frozen=True)
class AdaptPlan:
    reward_on: tuple[str, ...]
    episodes_per_member: int
    iterations: int
    convergence: ConvergenceConfig
    stop_at_convergence: bool


def adapt(
    optimizer: GradientFreeOptimizer,
    theta0: np.ndarray,
    rollouts: Rollouts,
    plan: AdaptPlan,
    seed: int,
    checkpointer: Checkpointer,
    progress_every_s: float = 5.0,
) -> tuple[ESState, Lifetime]:
    state = checkpointer.load()
    if state is None:
        state = optimizer.init(theta0, seed)
    elif state.dim != theta0.size:
        raise ValueError(
            f"checkpoint {checkpointer.path} holds {state.dim} weights but this policy has "
            f"{theta0.size}: delete it or point the run at another state directory"
        )
    else:
        log.info("resuming adaptation from %s at iteration %d", checkpointer.path, state.iteration)
    lifetime = Lifetime.from_json(state.extra.get("lifetime"))
    progress = ProgressLine(
        plan.iterations, "adapt", every_s=progress_every_s, start=state.iteration
    )
    window = plan.convergence.window
    while state.iteration < plan.iterations:
        if plan.stop_at_convergence and lifetime.at_convergence is not None:
            break
        started = time.perf_counter()
        population, state = optimizer.ask(state)
        weights = np.stack([population.candidate(j) for j in range(len(population))])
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
        if lifetime.at_convergence is None and has_converged(
            lifetime.episode_rewards, plan.convergence
        ):
            lifetime.at_convergence = lifetime.snapshot(info.iteration, state.wall_time_s)
            log.info("converged at iteration %d: %s", info.iteration, lifetime.at_convergence)
        _log_iteration(state, info, lifetime, values, first, window)
        state = state.replace(extra={"lifetime": lifetime.to_json()})
        checkpointer.save(state)
        progress.update(
            state.iteration, reward_pct=float(values.mean()), crashes=lifetime.counters.crashes
        )
    return state, lifetime


def _log_iteration(state, info, lifetime: Lifetime, values, first: int, window: int) -> None:
    # Logged before the checkpoint: a kill in between re-logs these steps, with equal values.
    counters = lifetime.counters
    log_metrics(
        {
            **es_step_metrics(state, info),
            "adapt/reward_pct": float(values.mean()),
            "adapt/best_member_reward_pct": float(values.max()),
            "adapt/averaged_reward_pct": averaged_reward(lifetime.episode_rewards, window),
            "adapt/cumulative_crashes": counters.crashes,
            "adapt/cumulative_lane_violations": counters.lane_violations,
            "adapt/episodes": counters.episodes,
            "adapt/env_steps": counters.steps,
            "adapt/km": counters.km,
            "adapt/driving_time_s": counters.driving_time_s,
            "adapt/wall_time_s": state.wall_time_s,
        },
        step=info.iteration,
    )
    for index in range(first, len(lifetime.episode_rewards)):
        log_metrics({"adapt/episode_reward_pct": lifetime.episode_rewards[index]}, step=index)
