"""Where the 2K evaluations of a population run: in this process, in local worker processes,
or in Ray actors.

Every backend evaluates the same float32 candidates with the same seeds, so for a deterministic
objective they return identical values. No backend pickles a candidate: the centre (and,
without a shared noise table, the directions) are written once per iteration into shared
memory blocks that workers on this machine read, each worker forms its members' candidates
there, and a task carries only member indices and seeds; with a noise table the worker builds
the same table once and a direction is an offset into it. Ray actors on other nodes read the
same arrays from Ray's object store instead.

Besides a plain objective F(θ, seed) evaluated member by member, a backend runs a *chunk
evaluator* (adaptation's lockstep rollouts): built once where the evaluations run, by the
picklable `setup` the backend was made with, and handed a contiguous chunk of members at a time
(their candidates as rows, and an argument per member), returning a result per member. The
members are a population's, or the centre repeated (every member the current iterate).
"""

from __future__ import annotations

import itertools
import os
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from itertools import repeat
from multiprocessing import resource_tracker, shared_memory
from typing import Any, Protocol

import numpy as np
from threadpoolctl import threadpool_limits

from gfpas.es.engine import Population, perturbed
from gfpas.es.noise import NoiseTable
from gfpas.workers import worker_pool

Objective = Callable[[np.ndarray, int], float]
"""F(θ, seed): the value (a reward, maximised) of parameters θ under evaluation seed `seed`."""

ChunkEvaluator = Callable[[np.ndarray, list[Any]], list[Any]]
"""f(candidates (m, n) float32, an argument per member) -> a result per member."""

BACKENDS = ("serial", "process", "ray")


class EvaluationBackend(Protocol):
    def evaluate(self, objective: Objective, population: Population) -> np.ndarray: ...

    def evaluate_chunks(
        self, center: np.ndarray, population: Population | None, args: list[Any]
    ) -> list[Any]: ...

    def close(self) -> None: ...


def candidates(center: np.ndarray, population: Population | None, members: range) -> np.ndarray:
    """Rows of `members`' candidates: the population's, or (None) the centre for each."""
    if population is None:
        return np.repeat(np.asarray(center, np.float32)[None], len(members), 0)
    return np.stack([population.candidate(j) for j in members])


class SerialBackend:
    """Evaluations in this process; a chunk evaluator gets the whole population as one chunk."""

    def __init__(self, setup: Callable[[], ChunkEvaluator] | None = None) -> None:
        self._evaluator = setup() if setup is not None else None

    def evaluate_chunks(
        self, center: np.ndarray, population: Population | None, args: list[Any]
    ) -> list[Any]:
        return _evaluator(self._evaluator)(candidates(center, population, range(len(args))), args)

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


# In a worker (a process of the pool, or a Ray actor's process): its chunk evaluator.
_WORKER: dict[str, ChunkEvaluator | None] = {}


def _init_worker(setup: Callable[[], ChunkEvaluator] | None) -> None:
    single_threaded_worker()
    _WORKER["evaluator"] = setup() if setup is not None else None


def _evaluator(evaluator: ChunkEvaluator | None) -> ChunkEvaluator:
    if evaluator is None:
        raise RuntimeError("this backend was made without a chunk evaluator (setup=None)")
    return evaluator


@dataclass(frozen=True)
class SharedPopulation:
    """What a worker on this machine needs to form any member of a population: shared-memory
    block names and shapes, the perturbation size, and the noise table's key when directions
    are offsets."""

    center: str
    dim: int
    c: float
    deltas: str | None
    directions: int
    offsets: tuple[int, ...] | None
    table: tuple | None

    def candidates(self, members: range) -> Iterator[np.ndarray]:
        center = np.ndarray((self.dim,), np.float32, _attach(self.center).buf)
        deltas = None
        if self.deltas is not None:
            shape = (self.directions, self.dim)
            deltas = np.ndarray(shape, np.float32, _attach(self.deltas).buf)
        for j in members:
            yield member_candidate(center, self.c, j, deltas, self.table, self.offsets)


@dataclass(frozen=True)
class StoredPopulation:
    """The same for a Ray actor on another node: the centre (and fresh directions) as
    references into Ray's object store, which ships them to that node once per iteration."""

    center: Any  # ray.ObjectRef of a float32 array
    c: float
    deltas: Any | None
    offsets: tuple[int, ...] | None
    table: tuple | None

    def candidates(self, members: range) -> Iterator[np.ndarray]:
        import ray

        center = ray.get(self.center)
        deltas = None if self.deltas is None else ray.get(self.deltas)
        for j in members:
            yield member_candidate(center, self.c, j, deltas, self.table, self.offsets)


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


@dataclass(frozen=True)
class _Travelling:
    """What a population's evaluations need besides member indices and seeds: the centre as
    float32, fresh directions (None with a noise table, or for the centre repeated), and the
    perturbation size, offsets and table key."""

    center: np.ndarray
    deltas: np.ndarray | None
    c: float
    offsets: tuple[int, ...] | None
    table: tuple | None


def _travelling(population: Population | None, center: np.ndarray | None) -> _Travelling:
    """`population`'s, or (None) `center` alone, every member being the centre."""
    if population is None:
        return _Travelling(np.asarray(center, np.float32), None, 0.0, None, None)
    table = population.table_key
    return _Travelling(
        center=np.asarray(population.center, np.float32),
        deltas=None if table else np.asarray(population.deltas, np.float32),
        c=float(population.c),
        offsets=tuple(int(o) for o in population.offsets) if table else None,
        table=table,
    )


class PopulationBlocks:
    """The shared-memory blocks a backend rewrites each iteration with the population's centre
    (and directions drawn afresh): a copy of about 1 ms for a 2.2 M-weight centre, where
    pickling it to each worker, or `ray.put` of a new object, costs ten times that."""

    def __init__(self) -> None:
        self._center, self._deltas = _SharedBlock(), _SharedBlock()

    def share(
        self, population: Population | None, center: np.ndarray | None = None
    ) -> SharedPopulation:
        """Write the centre (and fresh directions) into the blocks; with no population,
        `center` alone (every member is the centre)."""
        parts = _travelling(population, center)
        deltas = parts.deltas
        return SharedPopulation(
            center=self._center.holding(parts.center),
            dim=parts.center.size,
            c=parts.c,
            deltas=None if deltas is None else self._deltas.holding(deltas),
            directions=0 if deltas is None else len(deltas),
            offsets=parts.offsets,
            table=parts.table,
        )

    def close(self) -> None:
        self._center.close()
        self._deltas.close()


# In a worker: attached blocks by name, and noise tables by key, kept across iterations.
_attached: dict[str, shared_memory.SharedMemory] = {}
_tables: dict[tuple, NoiseTable] = {}


def _attach_untracked(name: str) -> shared_memory.SharedMemory:
    """Attach block `name` without leaving it registered with this process's own resource
    tracker, which would unlink it when this process ends: the creator of a block unlinks it."""
    block = shared_memory.SharedMemory(name=name)
    resource_tracker.unregister(block._name, "shared_memory")
    return block


def _attach(name: str) -> shared_memory.SharedMemory:
    if name not in _attached:
        # A Ray actor is not the backend's child and has a tracker of its own; spawned pool
        # workers share their parent's, so attaching there adds nothing to untrack.
        own = _WORKER.get("own_tracker")
        _attached[name] = _attach_untracked(name) if own else shared_memory.SharedMemory(name=name)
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
    if deltas is None and table is None:  # the centre repeated: no directions
        return center.copy()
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


SpreadPopulation = SharedPopulation | StoredPopulation


def _evaluate_chunk(source: SpreadPopulation, first: int, end: int, args: list[Any]) -> list[Any]:
    rows = np.stack(list(source.candidates(range(first, end))))
    return _evaluator(_WORKER.get("evaluator"))(rows, args)


def _evaluate_members(
    objective: Objective, source: SpreadPopulation, first: int, seeds: list[int]
) -> list[float]:
    members = range(first, first + len(seeds))
    candidates = source.candidates(members)
    return [float(objective(theta, seed)) for theta, seed in zip(candidates, seeds, strict=True)]


class ProcessBackend:
    """A pool of `workers` spawned processes kept alive across iterations.

    The objective must be picklable (a module-level function or a functools.partial of one),
    and so must `setup`, which each worker runs once to build its chunk evaluator.
    """

    def __init__(self, workers: int, setup: Callable[[], ChunkEvaluator] | None = None) -> None:
        if workers < 1:
            raise ValueError(f"evaluation.workers={workers!r} is not allowed: must be >= 1")
        self.workers = workers
        self._pool = worker_pool(workers, _init_worker, (setup,))
        self._blocks = PopulationBlocks()

    def share(
        self, population: Population | None, center: np.ndarray | None = None
    ) -> SharedPopulation:
        return self._blocks.share(population, center)

    def evaluate_chunks(
        self, center: np.ndarray, population: Population | None, args: list[Any]
    ) -> list[Any]:
        """The members split into one contiguous chunk per worker, each formed and evaluated
        there; results in member order."""
        shared = self.share(population, center)
        futures = [
            self._pool.submit(_evaluate_chunk, shared, a, b, args[a:b])
            for a, b in contiguous_chunks(len(args), self.workers)
        ]
        return [result for future in futures for result in future.result()]

    def evaluate(self, objective: Objective, population: Population) -> np.ndarray:
        """One task per member, so a slow member does not hold back a whole chunk."""
        shared = self.share(population)
        members = range(len(population))
        seeds = ([int(s)] for s in population.seeds)
        values = self._pool.map(
            _evaluate_members, repeat(objective), repeat(shared), members, seeds
        )
        return np.array([value for [value] in values], dtype=np.float64)

    def close(self, abandon: bool = False) -> None:
        """Shut the pool down once its work is done, or (`abandon`) stop its workers at once:
        a run that is ending on an exception reads no more results."""
        if abandon:
            self._pool.stop()
        else:
            self._pool.shutdown(wait=True, cancel_futures=True)
        self._blocks.close()

    def __enter__(self) -> ProcessBackend:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        self.close(abandon=exc_type is not None)


class _EvaluationActor:
    """A long-lived Ray actor on one core: evaluates a contiguous chunk of each population."""

    def __init__(self, setup: Callable[[], ChunkEvaluator] | None = None) -> None:
        # Its own resource tracker (see _attach) is a process: started here, not on the first
        # population.
        _WORKER["own_tracker"] = True
        resource_tracker.ensure_running()
        _init_worker(setup)

    def shares_memory_with(self, node: str, probe: str, token: bytes) -> bool:
        """Whether this actor can read the driver's shared-memory blocks: it runs on the
        driver's node `node`, and it finds `token` in the driver's block `probe`. (A Ray Client
        driver, ray://, is told the server's node id; a container may share a node id without
        sharing /dev/shm.)"""
        import ray

        return ray.get_runtime_context().get_node_id() == node and holds_token(probe, token)

    def evaluate_chunk(
        self, source: SpreadPopulation, first: int, end: int, args: list[Any]
    ) -> list[Any]:
        return _evaluate_chunk(source, first, end, args)

    def evaluate(
        self, objective: Objective, source: SpreadPopulation, first: int, seeds: list[int]
    ) -> list[float]:
        return _evaluate_members(objective, source, first, seeds)


def holds_token(name: str, token: bytes) -> bool:
    """Whether this process sees the shared-memory block `name`, beginning with `token`. The
    block is not registered with this process's resource tracker, so it stays its creator's."""
    try:
        block = _attach_untracked(name)
    except OSError:
        return False
    try:
        return bytes(block.buf[: len(token)]) == token
    finally:
        block.close()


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
    """`workers` long-lived Ray actors (one CPU and one BLAS thread each); the population is
    split into contiguous chunks, one per actor, as EvoTorch splits it, and each actor forms
    its own candidates. Per iteration the centre and the directions travel once (with a noise
    table only the offsets): actors that share this process's memory (its node, its /dev/shm)
    read them from the backend's shared-memory blocks, the others from one `ray.put` of each,
    zero-copy on their node."""

    def __init__(
        self,
        workers: int,
        address: str = "local",
        setup: Callable[[], ChunkEvaluator] | None = None,
    ) -> None:
        import ray

        if workers < 1:
            raise ValueError(f"evaluation.workers={workers!r} is not allowed: must be >= 1")
        connect_ray(address, workers)
        actor = ray.remote(num_cpus=1)(_EvaluationActor)
        self._actors = [actor.remote(setup) for _ in range(workers)]
        self._blocks = PopulationBlocks()
        self.shares_memory = self._probe_shared_memory()

    def _probe_shared_memory(self) -> list[bool]:
        """Per actor, whether it reads this process's shared-memory blocks (else the object
        store): asked once, with a block holding a random token."""
        import ray

        node = ray.get_runtime_context().get_node_id()
        token = os.urandom(16)
        probe = shared_memory.SharedMemory(create=True, size=len(token))
        try:
            probe.buf[: len(token)] = token
            asked = [a.shares_memory_with.remote(node, probe.name, token) for a in self._actors]
            return ray.get(asked)
        finally:
            probe.close()
            probe.unlink()

    def _sources(self, center: np.ndarray, population: Population | None) -> list:
        """What each actor forms its candidates from: the shared blocks where it can read
        them, the object store elsewhere (each written only if some actor reads it)."""
        import ray

        shared = stored = None
        if any(self.shares_memory):
            shared = self._blocks.share(population, center)
        if not all(self.shares_memory):
            parts = _travelling(population, center)
            stored = StoredPopulation(
                center=ray.put(parts.center),
                c=parts.c,
                deltas=None if parts.deltas is None else ray.put(parts.deltas),
                offsets=parts.offsets,
                table=parts.table,
            )
        return [shared if reads else stored for reads in self.shares_memory]

    def _chunks(self, count: int) -> list[tuple]:
        # Fewer members than actors leave the last actors idle.
        return list(zip(self._actors, contiguous_chunks(count, len(self._actors)), strict=False))

    def evaluate_chunks(
        self, center: np.ndarray, population: Population | None, args: list[Any]
    ) -> list[Any]:
        import ray

        sources = self._sources(center, population)
        chunks = [
            actor.evaluate_chunk.remote(source, a, b, args[a:b])
            for (actor, (a, b)), source in zip(self._chunks(len(args)), sources, strict=False)
        ]
        return [result for chunk in ray.get(chunks) for result in chunk]

    def evaluate(self, objective: Objective, population: Population) -> np.ndarray:
        import ray

        sources = self._sources(population.center, population)
        seeds = [int(s) for s in population.seeds]
        chunks = [
            actor.evaluate.remote(objective, source, a, seeds[a:b])
            for (actor, (a, b)), source in zip(self._chunks(len(population)), sources, strict=False)
        ]
        return np.array([v for chunk in ray.get(chunks) for v in chunk], dtype=np.float64)

    def close(self) -> None:
        import ray

        for actor in self._actors:
            ray.kill(actor)
        self._actors = []
        self._blocks.close()

    def __enter__(self) -> RayBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def make_backend(
    kind: str,
    workers: int = 2,
    ray_address: str = "local",
    setup: Callable[[], ChunkEvaluator] | None = None,
) -> SerialBackend | ProcessBackend | RayBackend:
    """The backend `evaluation.backend` names; `setup` builds the chunk evaluator where the
    evaluations run (once per worker)."""
    if kind == "serial":
        return SerialBackend(setup)
    if kind == "process":
        return ProcessBackend(workers, setup)
    if kind == "ray":
        return RayBackend(workers, ray_address, setup)
    raise ValueError(f"evaluation.backend={kind!r} is not allowed: choose one of {BACKENDS}")
