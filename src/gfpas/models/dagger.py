"""DAgger (Ross, Gordon and Bagnell 2011): the cloned policy drives, the expert labels every
state the policy reached, and training continues on the demonstrations plus those frames.

Demonstrations, even noise-injected ones, show the states the expert's own driving reaches;
a cloned policy makes its own mistakes and reaches others. A round of DAgger puts exactly
those states, labelled with the expert's action there, into the training set.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gfpas.driving.dataset import ShardWriter, read_shard_record
from gfpas.driving.env import DriveEnv, as_domain
from gfpas.driving.rollout import Policy, run_episode
from gfpas.driving.safety import SafetyCounters


class ExpertLabels:
    """Wraps a policy: it acts, and `label` holds the expert's action for the same state."""

    def __init__(self, policy: Policy) -> None:
        self.policy = policy
        self.label: np.ndarray | None = None

    def __call__(self, observation: np.ndarray, env: DriveEnv) -> np.ndarray:
        self.label = env.expert_action()
        return self.policy(observation, env)


def relabelled_shard(
    policy: Policy, domain: dict, seeds: list[int], path: Path, episode_offset: int = 0
) -> dict:
    """Drive `policy` from each seed, record every frame with the expert's action, and write
    the frames as one shard at `path` (atomically; an existing complete shard is kept)."""
    record = read_shard_record(path)
    if record is not None:
        return record
    env = DriveEnv(as_domain(domain))
    writer, counters, crashed = ShardWriter(), SafetyCounters(), 0
    labelled = ExpertLabels(policy)
    for number, seed in enumerate(seeds):
        record_step = writer.recorder(episode_offset + number, lambda action: labelled.label)
        result = run_episode(env, seed, labelled, on_step=record_step)
        counters.add(result.counters)
        crashed += int(result.crashed)
    summary = {"split": "dagger", "seeds": seeds, "crashed_episodes": crashed}
    return writer.write(path, {**summary, "safety": counters.to_dict()})
