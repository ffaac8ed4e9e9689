"""Where the 2K evaluations of a population run: in this process, or in local worker processes.

Both backends evaluate the same float32 candidates with the same seeds, so for a deterministic
objective they return identical values. The process backend never pickles a candidate: the
centre (and, without a shared noise table, the directions) go once per iteration into shared
memory, each worker forms its members' candidates there, and a task carries only a member
index and a seed; with a noise table the worker builds the same table once and a direction is
an offset into it.
"""

from __future__ import annotations

import itertools
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from itertools import repeat
from multiprocessing import shared_memory
from typing import Protocol

import numpy as np
from threadpoolctl import threadpool_limits

from gfpas.es.engine import Population, perturbed
from gfpas.es.noise import NoiseTable
from gfpas.workers import worker_pool

Objective = Callable[[np.ndarray, int], float]
"""F(θ, seed): the value (a reward, maximised) of parameters θ under evaluation seed `seed`."""

BACKENDS = ("serial", "process", "ray")


class EvaluationBackend(Protocol):
    def evaluate(self, objective: Objective, population: Population) -> np.ndarray: ...

    def close(self) -> None: ...


class SerialBackend:
    def evaluate(self, objective: Objective, population: Population) -> np.ndarray:
        return np.array(
            [
                objective(population.candidate(j), int(population.seeds[j]))
                for j in range(len(population))
            ],
            dtype=np.float64,
        )

    def close(self) -> None:
        pass

    def __enter__(self) -> SerialBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def single_threaded_worker() -> None:
    """Each worker gets one core; BLAS or torch thread pools of their own would oversubscribe
    (and a different thread count changes float sums in the last bits). numpy is loaded by the
    time a worker runs this, so the environment variables alone come too late for its BLAS:
    its pools are limited in place (threadpoolctl)."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"
    threadpool_limits(1)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


@dataclass(frozen=True)
class SharedPopulation:
    """What a worker needs to form any member of a population: shared-memory block names and
    shapes, the perturbation size, and the noise table's key when directions are offsets."""

    center: str
    dim: int
    c: float
    deltas: str | None
    directions: int
    offsets: tuple[int, ...] | None
    table: tuple | None


class _SharedBlock:
    """A shared-memory block this process owns, regrown when a population needs more."""

    def __init__(self) -> None:
        self.memory: shared_memory.SharedMemory | None = None

    def holding(self, array: np.ndarray) -> str:
        if self.memory is None or self.memory.size < array.nbytes:
            self.close()
            self.memory = shared_memory.SharedMemory(create=True, size=max(array.nbytes, 1))
        np.ndarray(array.shape, np.float32, self.memory.buf)[...] = array
        return self.memory.name

    def close(self) -> None:
        if self.memory is not None:
            self.memory.close()
            self.memory.unlink()
            self.memory = None


# In a worker: attached blocks by name, and noise tables by key, kept across iterations.
_attached: dict[str, shared_memory.SharedMemory] = {}
_tables: dict[tuple, NoiseTable] = {}


def _attach(name: str) -> shared_memory.SharedMemory:
    if name not in _attached:
        # Spawned workers share their parent's resource tracker, so attaching registers nothing
        # new; the parent, which created the block, unlinks it.
        _attached[name] = shared_memory.SharedMemory(name=name)
    return _attached[name]


def _table(key: tuple) -> NoiseTable:
    """This process's copy of the noise table `key` names, built on first use."""
    if key not in _tables:
        _tables[key] = NoiseTable(*key)
    return _tables[key]


def member_candidate(
    center: np.ndarray,
    c: float,
    member: int,
    deltas: np.ndarray | None = None,
    table: tuple | None = None,
    offsets: tuple[int, ...] | None = None,
) -> np.ndarray:
    """Member `member` of a population, formed where it is evaluated: along a row of
    `deltas`, or along the slice of noise table `table` at its direction's offset."""
    direction = member // 2
    if table is not None:
        offset = offsets[direction]
        delta = _table(table).values[offset : offset + center.size]
    else:
        delta = deltas[direction]
    return perturbed(center, c, member, delta)


def contiguous_chunks(count: int, parts: int) -> list[tuple[int, int]]:
    """range(count) cut into at most `parts` contiguous, non-empty (start, end) pieces of
    near-equal size: how a population is split over workers, as EvoTorch splits it."""
    bounds = np.linspace(0, count, parts + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in itertools.pairwise(bounds) if b > a]


def _shared_candidate(shared: SharedPopulation, member: int) -> np.ndarray:
    center = np.ndarray((shared.dim,), np.float32, _attach(shared.center).buf)
    deltas = None
    if shared.table is None:
        deltas = np.ndarray((shared.directions, shared.dim), np.float32, _attach(shared.deltas).buf)
    return member_candidate(center, shared.c, member, deltas, shared.table, shared.offsets)


def _evaluate_member(objective: Objective, shared: SharedPopulation, member: int, seed: int):
    return objective(_shared_candidate(shared, member), seed)


class ProcessBackend:
    """A pool of `workers` spawned processes kept alive across iterations.

    The objective must be picklable (a module-level function or a functools.partial of one).
    """

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ValueError(f"evaluation.workers={workers!r} is not allowed: must be >= 1")
        self.workers = workers
        self._pool = worker_pool(workers, single_threaded_worker)
        self._center, self._deltas = _SharedBlock(), _SharedBlock()

    def share(self, population: Population) -> SharedPopulation:
        """Write the centre (and directions drawn afresh) into shared memory."""
        center = np.asarray(population.center, dtype=np.float32)
        table = population.table_key
        return SharedPopulation(
            center=self._center.holding(center),
            dim=center.size,
            c=float(population.c),
            deltas=None if table else self._deltas.holding(np.asarray(population.deltas)),
            directions=len(population.deltas),
            offsets=tuple(int(o) for o in population.offsets) if table else None,
            table=table,
        )

    def evaluate(self, objective: Objective, population: Population) -> np.ndarray:
        shared = self.share(population)
        members = range(len(population))
        seeds = (int(s) for s in population.seeds)
        values = self._pool.map(_evaluate_member, repeat(objective), repeat(shared), members, seeds)
        return np.fromiter(values, dtype=np.float64)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._center.close()
        self._deltas.close()

    def __enter__(self) -> ProcessBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _EvaluationActor:
    """A long-lived Ray actor on one core: evaluates a contiguous chunk of each population."""

    def __init__(self) -> None:
        single_threaded_worker()

    def evaluate(
        self,
        objective: Objective,
        center: np.ndarray,
        deltas: np.ndarray | None,
        table: tuple | None,
        offsets: tuple[int, ...] | None,
        c: float,
        members: list[int],
        seeds: list[int],
    ) -> list[float]:
        return [
            float(objective(member_candidate(center, c, j, deltas, table, offsets), seed))
            for j, seed in zip(members, seeds, strict=True)
        ]


def connect_ray(address: str, workers: int) -> None:
    """Join the Ray cluster `address` names (evaluation.ray_address): "local" starts one in
    this process with `workers` CPUs unless one is running, "auto" finds a running one,
    anything else is a cluster's address."""
    import ray

    if ray.is_initialized():
        return
    quiet = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    if address == "local":
        ray.init(num_cpus=workers, **quiet)
    else:
        ray.init(address=address, **quiet)


class RayBackend:
    """`workers` long-lived Ray actors (one CPU and one BLAS thread each); per iteration the
    centre and the directions are put once in the object store (with a noise table only the
    offsets travel), and the population is split into contiguous chunks, one per actor, as
    EvoTorch splits it. Actors read the arrays zero-copy and form their candidates."""

    def __init__(self, workers: int, address: str = "local") -> None:
        import ray

        if workers < 1:
            raise ValueError(f"evaluation.workers={workers!r} is not allowed: must be >= 1")
        connect_ray(address, workers)
        actor = ray.remote(num_cpus=1)(_EvaluationActor)
        self._actors = [actor.remote() for _ in range(workers)]

    def evaluate(self, objective: Objective, population: Population) -> np.ndarray:
        import ray

        center = ray.put(np.asarray(population.center, dtype=np.float32))
        table = population.table_key
        deltas = None if table else ray.put(np.asarray(population.deltas, dtype=np.float32))
        offsets = tuple(int(o) for o in population.offsets) if table else None
        chunks = [
            actor.evaluate.remote(
                objective,
                center,
                deltas,
                table,
                offsets,
                float(population.c),
                list(range(a, b)),
                [int(s) for s in population.seeds[a:b]],
            )
            # Fewer members than actors leave the last actors idle.
            for actor, (a, b) in zip(
                self._actors, contiguous_chunks(len(population), len(self._actors)), strict=False
            )
        ]
        return np.array([v for chunk in ray.get(chunks) for v in chunk], dtype=np.float64)

    def close(self) -> None:
        import ray

        for actor in self._actors:
            ray.kill(actor)
        self._actors = []

    def __enter__(self) -> RayBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def make_backend(
    kind: str, workers: int = 2, ray_address: str = "local"
) -> SerialBackend | ProcessBackend | RayBackend:
    if kind == "serial":
        return SerialBackend()
    if kind == "process":
        return ProcessBackend(workers)
    if kind == "ray":
        return RayBackend(workers, ray_address)
    raise ValueError(f"evaluation.backend={kind!r} is not allowed: choose one of {BACKENDS}")
