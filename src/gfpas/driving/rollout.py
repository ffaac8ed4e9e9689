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


def run_episode(
    env: DriveEnv,
    seed: int,
    policy: Policy,
    on_step: Callable[[np.ndarray, np.ndarray, dict], None] | None = None,
) -> Episode:
    """Drive one episode from `env.reset(seed)`; `on_step(obs, action, info)` sees each step
    (the observation the action was chosen from, and the info of the step it led to)."""
    observation, info = env.reset(seed=seed)
    episode = Episode(seed, info["road"], info["condition"], env.max_steps)
    while True:
        action = policy(observation, env)
        next_observation, reward, terminated, truncated, step_info = env.step(action)
        if on_step is not None:
            on_step(observation, action, {**step_info, "pre": info})
        episode.reward += reward
        episode.counters.record_step(step_info, env.dt)
        observation, info = next_observation, step_info
        if terminated or truncated:
            episode.crashed = bool(terminated)
            episode.counters.episodes = 1
            return episode
