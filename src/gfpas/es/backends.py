"""Where the 2K evaluations of a population run: in this process, or in local worker processes.

Both backends evaluate the same float32 candidates with the same seeds, so for a deterministic
objective they return identical values.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Protocol

import numpy as np

from gfpas.es.engine import Population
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
    # Each worker gets one core; BLAS or torch thread pools of their own would oversubscribe.
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"


class ProcessBackend:
    """A pool of `workers` spawned processes kept alive across iterations.

    The objective must be picklable (a module-level function or a functools.partial of one).
    """

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ValueError(f"evaluation.workers={workers!r} is not allowed: must be >= 1")
        self.workers = workers
        self._pool = worker_pool(workers, single_threaded_worker)

    def evaluate(self, objective: Objective, population: Population) -> np.ndarray:
        candidates = (population.candidate(j) for j in range(len(population)))
        seeds = (int(s) for s in population.seeds)
        return np.fromiter(self._pool.map(objective, candidates, seeds), dtype=np.float64)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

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
