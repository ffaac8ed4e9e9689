"""Episodes of a population of policies: in lockstep (one batched forward per step), one
policy at a time (the reference the bench compares against), or split across processes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gfpas.adapt.policy import PolicyFamily
from gfpas.driving.domains import DomainConfig
from gfpas.driving.env import DriveEnv
from gfpas.driving.rollout import Episode, EpisodeRun
from gfpas.es.backends import connect_ray, contiguous_chunks, single_threaded_worker
from gfpas.workers import worker_pool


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
    family: PolicyFamily, weights: np.ndarray, jobs: list[list[EpisodeJob]], envs: EnvPool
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
    family: PolicyFamily, weights: np.ndarray, jobs: list[list[EpisodeJob]], envs: EnvPool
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


# --- across processes -----------------------------------------------------------------------

_WORKER: dict = {}


def _init_worker(family: PolicyFamily, domains: dict[str, DomainConfig]) -> None:
    single_threaded_worker()
    _WORKER["family"] = family
    _WORKER["envs"] = EnvPool(domains)


def _lockstep_chunk(weights: np.ndarray, jobs: list[list[EpisodeJob]]) -> list[list[Episode]]:
    return lockstep(_WORKER["family"], weights, jobs, _WORKER["envs"])


class ProcessRollouts:
    """The population split into `workers` contiguous chunks, each run in lockstep in its own
    spawned process (kept alive across iterations)."""

    def __init__(self, family: PolicyFamily, domains: dict[str, DomainConfig], workers: int):
        self.workers = workers
        self._pool = worker_pool(workers, _init_worker, (family, domains))

    def __call__(self, weights: np.ndarray, jobs: list[list[EpisodeJob]]) -> list[list[Episode]]:
        futures = [
            self._pool.submit(_lockstep_chunk, weights[a:b], jobs[a:b])
            for a, b in contiguous_chunks(len(jobs), self.workers)
        ]
        return [episodes for future in futures for episodes in future.result()]

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class _RolloutActor:
    """A Ray actor on one core holding its environments: drives a chunk of the population."""

    def __init__(self, family: PolicyFamily, domains: dict[str, DomainConfig]) -> None:
        _init_worker(family, domains)

    def drive(
        self, weights: np.ndarray, first: int, end: int, jobs: list[list[EpisodeJob]]
    ) -> list[list[Episode]]:
        """Members first..end-1: their rows of the whole population's weights (read in place
        from the object store)."""
        return _lockstep_chunk(weights[first:end], jobs)


class RayRollouts:
    """ProcessRollouts' split on long-lived Ray actors: the population's weights are put once
    per iteration in the object store, and each actor drives its contiguous chunk."""

    def __init__(
        self, family: PolicyFamily, domains: dict[str, DomainConfig], workers: int, address: str
    ):
        import ray

        connect_ray(address, workers)
        actor = ray.remote(num_cpus=1)(_RolloutActor)
        self._actors = [actor.remote(family, domains) for _ in range(workers)]

    def __call__(self, weights: np.ndarray, jobs: list[list[EpisodeJob]]) -> list[list[Episode]]:
        import ray

        shared = ray.put(weights)
        chunks = [
            actor.drive.remote(shared, a, b, jobs[a:b])
            # Fewer members than actors leave the last actors idle.
            for actor, (a, b) in zip(
                self._actors, contiguous_chunks(len(jobs), len(self._actors)), strict=False
            )
        ]
        return [episodes for chunk in ray.get(chunks) for episodes in chunk]

    def close(self) -> None:
        import ray

        for actor in self._actors:
            ray.kill(actor)
        self._actors = []
