"""Where the 2K evaluations of a population run: in this process, or in local worker processes.

Both backends evaluate the same float32 candidates with the same seeds, so for a deterministic
objective they return identical values. The process backend never pickles a candidate: the
centre (and, without a shared noise table, the directions) go once per iteration into shared
memory, each worker forms its members' candidates there, and a task carries only a member
index and a seed; with a noise table the worker builds the same table once and a direction is
an offset into it.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from itertools import repeat
from multiprocessing import shared_memory
from typing import Protocol

import numpy as np
from threadpoolctl import threadpool_limits

from gfpas.es.engine import Population
from gfpas.es.noise import NoiseTable
from gfpas.workers import worker_pool

Objective = Callable[[np.ndarray, int], float]
"""F(θ, seed): the value (a reward, maximised) of parameters θ under evaluation seed `seed`."""

BACKENDS = ("serial", "process")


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


def _shared_candidate(shared: SharedPopulation, member: int) -> np.ndarray:
    center = np.ndarray((shared.dim,), np.float32, _attach(shared.center).buf)
    direction, negative = divmod(member, 2)
    if shared.table is not None:
        if shared.table not in _tables:
            _tables[shared.table] = NoiseTable(*shared.table)
        offset = shared.offsets[direction]
        delta = _tables[shared.table].values[offset : offset + shared.dim]
    else:
        deltas = np.ndarray((shared.directions, shared.dim), np.float32, _attach(shared.deltas).buf)
        delta = deltas[direction]
    return center + np.float32((-1.0 if negative else 1.0) * shared.c) * delta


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


def make_backend(kind: str, workers: int = 2) -> SerialBackend | ProcessBackend:
    if kind == "serial":
        return SerialBackend()
    if kind == "process":
        return ProcessBackend(workers)
    raise ValueError(f"evaluation.backend={kind!r} is not allowed: choose one of {BACKENDS}")
