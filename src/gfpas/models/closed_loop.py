"""Driving a trained network closed-loop: seeded episodes, their totals, recorded frames.

Used by task=evaluate, by task=bc's check after training and by task=adapt's target test.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from gfpas.driving.dataset import episode_seed
from gfpas.driving.domains import DomainConfig
from gfpas.driving.env import DriveEnv, as_domain
from gfpas.driving.rollout import Episode, Policy, run_episode
from gfpas.driving.safety import SafetyCounters
from gfpas.models.cloning import BehaviouralCloning
from gfpas.progress import ProgressLine


@dataclass
class DriveResult:
    """What `drive_policy` measured: the totals, each episode, and the recorded frames."""

    # episodes, crash_free_pct, crashes, crashes_per_km, lane_violations,
    # lane_violations_per_km, km, reward_pct (mean over episodes), reward_pct_std.
    metrics: dict[str, float]
    episodes: list[Episode]
    # One list per recorded episode: the uint8 (66, 200, 3) observation of each step.
    frames: list[list[np.ndarray]] = field(default_factory=list)


def crash_free_pct(episodes: list[Episode]) -> float:
    return 100.0 * sum(not episode.crashed for episode in episodes) / len(episodes)


def mean_reward_pct(episodes: list[Episode]) -> float:
    return float(np.mean([episode.reward_pct for episode in episodes]))


# The per-episode table task=evaluate logs (episodes.csv), one row per episode.
EPISODE_COLUMNS = (
    "episode", "seed", "road", "condition", "reward_pct", "crashed", "collision", "off_road",
    "lane_violations", "km", "steps",
)  # fmt: skip


def episode_rows(episodes: list[Episode]) -> list[dict[str, object]]:
    """Each driven episode as a row of EPISODE_COLUMNS: where it was, how it ended."""
    return [
        {
            "episode": k,
            "seed": episode.seed,
            "road": episode.road,
            "condition": episode.condition,
            "reward_pct": episode.reward_pct,
            "crashed": int(episode.crashed),
            "collision": episode.counters.collisions,
            "off_road": episode.counters.off_road,
            "lane_violations": episode.counters.lane_violations,
            "km": episode.counters.km,
            "steps": episode.counters.steps,
        }
        for k, episode in enumerate(episodes)
    ]


def breakdown(episodes: list[Episode], by: str) -> dict[str, dict[str, int | float]]:
    """The episodes grouped by `by` ("road" or "condition"): per group its episodes,
    crash-free %, mean reward % and its crashes split into collisions and exits off the road.
    Where a policy crashes (a road, a weather) is what a mean over the domain hides."""
    groups: dict[str, list[Episode]] = {}
    for episode in episodes:
        groups.setdefault(getattr(episode, by), []).append(episode)
    return {
        name: {
            "episodes": len(group),
            "crash_free_pct": crash_free_pct(group),
            "reward_pct": mean_reward_pct(group),
            "collisions": sum(e.counters.collisions for e in group),
            "off_road": sum(e.counters.off_road for e in group),
        }
        for name, group in sorted(groups.items())
    }


def network_policy(model: BehaviouralCloning) -> Policy:
    """The network as a driving policy (eval mode, no gradients)."""
    model.eval()

    def act(observation: np.ndarray, env: DriveEnv) -> np.ndarray:
        # On the model's device (a GPU after a training there), the action back on the CPU.
        frame = torch.from_numpy(np.ascontiguousarray(observation))[None].to(model.device)
        with torch.no_grad():
            return model(frame)[0].cpu().numpy()

    return act


def _recorder(frames: list[np.ndarray]):
    """An `on_step` that keeps a copy of each observation the policy acted on."""
    return lambda observation, action, info: frames.append(observation.copy())


def drive_policy(
    model: BehaviouralCloning,
    domain: DomainConfig | dict,
    episodes: int,
    seed: int,
    record: int = 0,
    progress_every_s: float = 5.0,
) -> DriveResult:
    """Drive `episodes` seeded episodes of `domain` with the network; keep the frames the
    network saw in the first `record` of them."""
    domain = as_domain(domain)
    env = DriveEnv(domain)
    policy = network_policy(model)
    total, driven, frames = SafetyCounters(), [], []
    # 50 full-length episodes of a large network take minutes on a CPU.
    progress = ProgressLine(episodes, f"drive {domain.name}", every_s=progress_every_s)
    for k in range(episodes):
        on_step = None
        if k < record:
            frames.append([])
            on_step = _recorder(frames[-1])
        episode = run_episode(env, episode_seed(seed, "test", 2_000_000 + k), policy, on_step)
        total.add(episode.counters)
        driven.append(episode)
        progress.update(k + 1, crashes=total.crashes, reward_pct=mean_reward_pct(driven))
    rewards = [episode.reward_pct for episode in driven]
    metrics = {
        "episodes": episodes,
        "crash_free_pct": crash_free_pct(driven),
        "crashes": total.crashes,
        "crashes_per_km": total.per_km(total.crashes),
        "lane_violations": total.lane_violations,
        "lane_violations_per_km": total.per_km(total.lane_violations),
        "km": total.km,
        "reward_pct": mean_reward_pct(driven),
        "reward_pct_std": float(np.std(rewards)),
    }
    return DriveResult(metrics, driven, frames)
