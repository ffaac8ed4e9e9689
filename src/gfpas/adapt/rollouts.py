"""Episodes of a population of policies: in lockstep (one batched forward per step), or one
policy at a time (the reference the bench compares against); `DrivingEvaluator` runs either
on any evaluation backend (es.backends), which splits the population over its workers."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from gfpas.adapt.policy import Parameterisation, PolicyFamily
from gfpas.driving.domains import DomainConfig
from gfpas.driving.env import DriveEnv
from gfpas.driving.rollout import Episode, EpisodeRun


@dataclass(frozen=True)
class EpisodeJob:
    """One episode a member drives: in which domain, from which seed."""

    domain: str
    seed: int


class EnvPool:
    """One DriveEnv per (domain, member slot), made on first use and reused."""

    def __init__(self, domains: dict[str, DomainConfig]) -> None:
        self.domains = domains
        self._envs: dict[tuple[str, int], DriveEnv] = {}

    def get(self, domain: str, slot: int) -> DriveEnv:
        key = (domain, slot)
        if key not in self._envs:
            self._envs[key] = DriveEnv(self.domains[domain])
        return self._envs[key]


def lockstep(
    family: PolicyFamily,
    weights: np.ndarray | torch.Tensor,
    jobs: list[list[EpisodeJob]],
    envs: EnvPool,
) -> list[list[Episode]]:
    """Member j drives jobs[j] in order; all members step together, one forward per step."""
    results: list[list[Episode]] = [[] for _ in jobs]
    queues = [list(member) for member in jobs]
    runs: list[EpisodeRun | None] = [None] * len(jobs)

    def start(j: int) -> None:
        runs[j] = None
        if queues[j]:
            job = queues[j].pop(0)
            runs[j] = EpisodeRun(envs.get(job.domain, j), job.seed)

    for j in range(len(jobs)):
        start(j)
    while True:
        active = [j for j, run in enumerate(runs) if run is not None]
        if not active:
            return results
        frames = np.stack([runs[j].observation for j in active])
        actions = family.act(weights[active], frames)
        for action, j in zip(actions, active, strict=True):
            run = runs[j]
            run.step(action)
            if run.done:
                results[j].append(run.episode)
                start(j)


def one_at_a_time(
    family: PolicyFamily,
    weights: np.ndarray | torch.Tensor,
    jobs: list[list[EpisodeJob]],
    envs: EnvPool,
) -> list[list[Episode]]:
    """The same episodes, each member's in turn, one frame per forward pass."""
    results = []
    for j, member in enumerate(jobs):
        episodes = []
        for job in member:
            run = EpisodeRun(envs.get(job.domain, j), job.seed)
            while not run.done:
                run.step(family.act(weights[j : j + 1], run.observation[None])[0])
            episodes.append(run.episode)
        results.append(episodes)
    return results


class DrivingEvaluator:
    """Adaptation's chunk evaluator (see es.backends): member j's candidate made into weights
    by the parameterisation, then its episodes `args[j]` driven, in lockstep (or one policy at
    a time, the reference). Built once where the evaluations run; its environments are kept
    across iterations."""

    def __init__(
        self,
        family: PolicyFamily,
        parameterisation: Parameterisation,
        domains: dict[str, DomainConfig],
        together: bool = True,
    ) -> None:
        self.family = family
        self.parameterisation = parameterisation
        self.envs = EnvPool(domains)
        self.drive = lockstep if together else one_at_a_time

    def __call__(self, candidates: np.ndarray, jobs: list[list[EpisodeJob]]) -> list[list[Episode]]:
        weights = self.family.on_device(self.parameterisation.weights(candidates))
        return self.drive(self.family, weights, jobs, self.envs)
