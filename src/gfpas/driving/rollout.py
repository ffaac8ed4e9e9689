"""Driving whole episodes with a policy, counting every crash and lane violation."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from gfpas.driving.env import DriveEnv
from gfpas.driving.safety import SafetyCounters

Policy = Callable[[np.ndarray, DriveEnv], np.ndarray]
"""(observation, env) → action (steering, throttle, brake)."""


def expert_policy(observation: np.ndarray, env: DriveEnv) -> np.ndarray:
    return env.expert_action()


@dataclass
class Episode:
    seed: int
    road: str
    condition: str
    max_steps: int
    reward: float = 0.0
    crashed: bool = False
    counters: SafetyCounters = field(default_factory=SafetyCounters)

    @property
    def reward_pct(self) -> float:
        """Reward as a percentage of the most the episode's time limit allows (2 per step)."""
        return 100.0 * self.reward / (2.0 * self.max_steps) if self.max_steps else 0.0


class EpisodeRun:
    """One episode in progress: reset on creation, then `step(action)` until `done`.

    Lets a caller drive many episodes in lockstep (one batched policy call per step)."""

    def __init__(self, env: DriveEnv, seed: int) -> None:
        self.env = env
        self.observation, self.info = env.reset(seed=seed)
        self.episode = Episode(seed, self.info["road"], self.info["condition"], env.max_steps)
        self.done = False

    def step(self, action: np.ndarray) -> tuple[dict, dict]:
        """(info of this step, info of the step before it)."""
        observation, reward, terminated, truncated, info = self.env.step(action)
        self.episode.reward += reward
        self.episode.counters.record_step(info, self.env.dt)
        previous, self.observation, self.info = self.info, observation, info
        if terminated or truncated:
            self.episode.crashed = bool(terminated)
            self.episode.counters.episodes = 1
            self.done = True
        return info, previous


def run_episode(
    env: DriveEnv,
    seed: int,
    policy: Policy,
    on_step: Callable[[np.ndarray, np.ndarray, dict], None] | None = None,
) -> Episode:
    """Drive one episode from `env.reset(seed)`; `on_step(obs, action, info)` sees each step
    (the observation the action was chosen from, and the info of the step it led to)."""
    run = EpisodeRun(env, seed)
    while not run.done:
        observation = run.observation
        action = policy(observation, env)
        info, previous = run.step(action)
        if on_step is not None:
            on_step(observation, action, {**info, "pre": previous})
    return run.episode
