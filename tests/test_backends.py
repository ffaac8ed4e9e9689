from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
import threading
import time
from multiprocessing import shared_memory
from pathlib import Path

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

import gfpas.tasks
from gfpas import schema
from gfpas.es import (
    GradientFreeOptimizer,
    OptimizerConfig,
    ProcessBackend,
    SerialBackend,
    objectives,
    optimize,
)
from gfpas.tasks import run_task
from gfpas.termination import Terminated, signals_raise


@pytest.mark.parametrize("noise_table_size", [0, 5000])
def test_process_backend_gives_the_same_result_as_serial(noise_table_size):
    cfg = OptimizerConfig(
        population=4, common_random_numbers=False, noise_table_size=noise_table_size
    )
    theta0 = np.ones(200, np.float32)
    serial = optimize(
        GradientFreeOptimizer(cfg), objectives.noisy_quadratic, theta0, 5, 3, SerialBackend()
    )
    with ProcessBackend(workers=2) as backend:
        parallel = optimize(
            GradientFreeOptimizer(cfg), objectives.noisy_quadratic, theta0, 5, 3, backend
        )
    assert np.array_equal(serial.theta, parallel.theta)
    assert serial.best_value == parallel.best_value


def test_process_backend_returns_values_in_member_order():
    opt = GradientFreeOptimizer(OptimizerConfig(population=3))
    population, _ = opt.ask(opt.init(np.arange(6.0), seed=1))
    with ProcessBackend(workers=2) as backend:
        values = backend.evaluate(objectives.sphere, population)
    expected = [objectives.sphere(population.candidate(j)) for j in range(len(population))]
    assert values.tolist() == expected


def test_workers_get_block_names_and_offsets_not_candidates():
    """A task's payload is a few hundred bytes whatever the dimension; the workers form the
    candidates from shared memory (and, with a noise table, from their own copy of it)."""
    import pickle

    for size in (0, 400_000):
        opt = GradientFreeOptimizer(OptimizerConfig(population=4, noise_table_size=size))
        population, _ = opt.ask(opt.init(np.ones(100_000), seed=2))
        with ProcessBackend(workers=2) as backend:
            shared = backend.share(population)
            assert len(pickle.dumps(shared)) < 1000  # a candidate alone is 400 kB
            values = backend.evaluate(objectives.sphere, population)
        # The workers' BLAS runs one thread; a dot product of 100 k numbers on several threads
        # sums in another order, so the reference is computed on one thread too.
        with threadpool_limits(1):
            expected = [objectives.sphere(population.candidate(j)) for j in range(len(population))]
        assert values.tolist() == expected


def test_workers_run_single_threaded_blas():
    with ProcessBackend(workers=1) as backend:
        (pools,) = backend._pool.map(blas_threads, [0])
    assert pools and all(threads == 1 for threads in pools)


def mark_then_sleep(marker: str, theta: np.ndarray, seed: int) -> float:
    Path(marker).touch()
    time.sleep(60)
    return 0.0


def test_a_signalled_evaluation_stops_its_workers_instead_of_waiting_for_them(tmp_path):
    """SIGTERM while a process backend's work is in flight (a search's child trainings take
    minutes each) ends the run at once: the workers are killed, not waited for."""
    marker = tmp_path / "started"
    opt = GradientFreeOptimizer(OptimizerConfig(population=1))
    population, _ = opt.ask(opt.init(np.zeros(4), seed=0))
    workers = []
    left = threading.Event()  # set once the handler is gone: a SIGTERM then would end pytest

    def signal_once_started(backend: ProcessBackend) -> None:
        deadline = time.monotonic() + 60
        while not marker.exists() and time.monotonic() < deadline and not left.is_set():
            time.sleep(0.05)
        if marker.exists() and not left.is_set():
            workers.extend(backend._pool._processes.values())
            os.kill(os.getpid(), signal.SIGTERM)

    try:
        with signals_raise(), pytest.raises(Terminated), ProcessBackend(workers=1) as backend:
            threading.Thread(target=signal_once_started, args=(backend,), daemon=True).start()
            backend.evaluate(functools.partial(mark_then_sleep, str(marker)), population)
    finally:
        left.set()
    assert marker.exists()
    # Waited for, the worker would have finished its member and exited 0 at shutdown.
    assert [worker.exitcode for worker in workers] == [-signal.SIGKILL]


def blas_threads(_: int) -> list[int]:
    from threadpoolctl import threadpool_info

    return [pool["num_threads"] for pool in threadpool_info()]


# task=es_bench and task=adapt evaluate a population: on the process backend as on serial.
# Each run in a state directory of its own: the backend is not part of a run's identity, so a
# second run in the first's directory would resume its finished state, not compute anything.
BACKEND_TASKS = {
    "es_bench": ["task=es_bench", "preset=smoke"],
    "adapt": ["task=adapt", "preset=smoke", "model=tiny", "optimizer.population=2",
              "task.init=random", "task.stop_at_convergence=false"],
}  # fmt: skip


# task=adapt on the backends is also covered, member by member, by test_adapt.py's
# test_a_backend_drives_the_members_and_the_centre_that_the_evaluator_drives_here: its whole
# run here is in make test-slow, to keep make test near its budget.
@pytest.mark.parametrize("task", ["es_bench", pytest.param("adapt", marks=pytest.mark.slow)])
def test_a_population_task_gives_the_same_result_on_either_backend(make_cfg, tmp_path, task):
    results = {}
    for backend in ("serial", "process"):
        cfg = make_cfg(
            *BACKEND_TASKS[task],
            f"evaluation.backend={backend}",
            "evaluation.workers=2",
            "tracking.enabled=false",
            f"paths.state_dir={tmp_path}/{backend}",
        )
        schema.validate(cfg)
        results[backend] = run_task(cfg)
    serial, process = results["serial"], results["process"]
    if task == "es_bench":
        for key in ("es_bench/initial_value", "es_bench/final_value"):
            assert process[key] == serial[key]
        assert serial["es_bench/final_value"] > serial["es_bench/initial_value"]  # maximised
        return
    # Rewards and counted events are identical. Distances agree to the float32 rounding of
    # the actions: a worker batches its share of the population, serial all of it.
    lives = serial["lifetime"], process["lifetime"]
    for counters in ("counters", "centre_counters"):
        distances = [life[counters].pop("distance_m") for life in lives]
        assert distances[1] == pytest.approx(distances[0], rel=1e-6)
    assert lives[1] == lives[0]
    assert lives[0]["counters"]["episodes"] > 0


def test_the_search_is_unchanged_by_the_backend(make_cfg):
    # task=search does not read evaluation.backend: its children train one after another.
    search = ["task=search", "preset=smoke", "search_space=tiny", "optimizer.population=2",
              "task.child_trainings=3", "tracking.enabled=false"]  # fmt: skip
    # One state directory, started over: the second search finds every child in the cache.
    serial = run_task(make_cfg(*search, "evaluation.backend=serial"))
    process = run_task(make_cfg(*search, "evaluation.backend=process", "resume=false"))
    assert process["decisions"] == serial["decisions"]
    assert process["best_arch"] == serial["best_arch"]


def test_only_the_population_tasks_read_the_backend():
    # The README says which tasks evaluation.backend affects: these three, no other.
    tasks = Path(gfpas.tasks.__file__).parent
    readers = {p.stem for p in tasks.glob("*.py") if "cfg.evaluation" in p.read_text()}
    assert readers == {"es_bench", "adapt", "search"}


HOLDS_TOKEN = """
import sys
from gfpas.es.backends import holds_token
print(holds_token(sys.argv[1], bytes.fromhex(sys.argv[2])))
"""


def test_another_process_sees_a_probe_block_by_its_token_and_leaves_it_in_place():
    """How the Ray backend finds the actors that can read its shared memory: a process of its
    own (as an actor is: not a child sharing this resource tracker) finds the token in the
    block, refuses another token or a missing block, and its exit does not unlink the block."""
    token = os.urandom(16)
    block = shared_memory.SharedMemory(create=True, size=len(token))
    block.buf[: len(token)] = token

    def seen(name: str, expected: bytes) -> str:
        command = [sys.executable, "-c", HOLDS_TOKEN, name, expected.hex()]
        return subprocess.run(command, capture_output=True, text=True, check=True).stdout.strip()

    try:
        assert seen(block.name, token) == "True"
        assert seen(block.name, bytes(len(token))) == "False"
        assert seen(block.name + "_missing", token) == "False"
        # The other processes' resource trackers have ended with them: the block is still here.
        time.sleep(0.5)
        again = shared_memory.SharedMemory(name=block.name)
        assert bytes(again.buf[: len(token)]) == token
        again.close()
    finally:
        block.close()
        block.unlink()
