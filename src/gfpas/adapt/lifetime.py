"""Safety over a whole learning lifetime and convergence of the centre policy.

Every episode counts, the centre's and every perturbed policy's: crashes, lane-violation
events, episodes, env steps and km accumulate from the first iteration, across resumes (the
totals live in the optimizer's checkpoint, saved with the iteration that produced them; wall
time is the optimizer state's own `wall_time_s`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from gfpas.adapt.config import ConvergenceConfig
from gfpas.driving.rollout import Episode
from gfpas.driving.safety import SafetyCounters


def averaged_reward(episode_rewards: list[float], window: int) -> float:
    return float(np.mean(episode_rewards[-window:])) if episode_rewards else float("nan")


def has_converged(centre_reward_pct: float, cfg: ConvergenceConfig) -> bool:
    return centre_reward_pct >= cfg.level - cfg.tolerance


@dataclass
class Lifetime:
    # Every episode: the centre's and the perturbed policies'.
    counters: SafetyCounters = field(default_factory=SafetyCounters)
    # The centre's share of `counters`.
    centre_counters: SafetyCounters = field(default_factory=SafetyCounters)
    # Reward % of every perturbed policy's episode, in the order driven (member by member).
    episode_rewards: list[float] = field(default_factory=list)
    # The centre's mean reward % at each iteration (index 0: the starting policy).
    centre_rewards: list[float] = field(default_factory=list)
    # The reward % of the centre kept at each iteration: the driven one, or where the
    # safeguard took the step back, the one kept before it (the policy the run would return).
    kept_rewards: list[float] = field(default_factory=list)
    # The reward % of each fixed centre episode: the starting policy's, and the kept centre's
    # (the same episodes, so their difference pairs episode by episode: the gain's spread).
    start_centre_episode_rewards: list[float] = field(default_factory=list)
    kept_centre_episode_rewards: list[float] = field(default_factory=list)
    # Steps the safeguard took back.
    undone_steps: int = 0
    # The totals when convergence was first detected; None until then.
    at_convergence: dict[str, Any] | None = None

    def add(self, episodes: list[Episode], centre: bool = False) -> None:
        for episode in episodes:
            self.counters.add(episode.counters)
            if centre:
                self.centre_counters.add(episode.counters)
            else:
                self.episode_rewards.append(episode.reward_pct)

    def snapshot(self, iteration: int, wall_time_s: float) -> dict[str, Any]:
        return {
            "iteration": iteration,
            "episodes": self.counters.episodes,
            "steps": self.counters.steps,
            "crashes": self.counters.crashes,
            "lane_violations": self.counters.lane_violations,
            "km": self.counters.km,
            "driving_time_s": self.counters.driving_time_s,
            "wall_time_s": wall_time_s,
        }

    def to_json(self) -> dict[str, Any]:
        return {
            "counters": asdict(self.counters),
            "centre_counters": asdict(self.centre_counters),
            "episode_rewards": self.episode_rewards,
            "centre_rewards": self.centre_rewards,
            "kept_rewards": self.kept_rewards,
            "start_centre_episode_rewards": self.start_centre_episode_rewards,
            "kept_centre_episode_rewards": self.kept_centre_episode_rewards,
            "undone_steps": self.undone_steps,
            "at_convergence": self.at_convergence,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any] | None) -> Lifetime:
        if not data:
            return cls()
        return cls(
            counters=SafetyCounters.from_dict(data["counters"]),
            centre_counters=SafetyCounters.from_dict(data["centre_counters"]),
            episode_rewards=list(data["episode_rewards"]),
            centre_rewards=list(data["centre_rewards"]),
            kept_rewards=list(data["kept_rewards"]),
            # Absent from checkpoints written before they were kept: the run resumes without.
            start_centre_episode_rewards=list(data.get("start_centre_episode_rewards", [])),
            kept_centre_episode_rewards=list(data.get("kept_centre_episode_rewards", [])),
            undone_steps=data["undone_steps"],
            at_convergence=data["at_convergence"],
        )
