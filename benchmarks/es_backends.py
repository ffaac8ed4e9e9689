"""The process and Ray backends against the serial one, side by side in one run.

Both run the same iterations of the same optimizer from the same seed (their iterates are
compared too); the pool is started and warmed before timing. Rows: a slow objective (≥ 50 ms
a call, where parallel workers pay: target ≥ 1.8× on 2 cores) and a cheap one at the large
network's 2.2 M weights (where shipping candidates used to cost more than evaluating them:
target no slower than serial), each with fresh directions and with a shared noise table.
The Ray backend runs on a local Ray instance with `--workers` CPUs (skipped without ray).
"""

from __future__ import annotations

import argparse
import functools
import os
import time

import numpy as np
from threadpoolctl import threadpool_limits

from gfpas.es import (
    GradientFreeOptimizer,
    OptimizerConfig,
    ProcessBackend,
    RayBackend,
    SerialBackend,
    optimize,
)
from gfpas.es.objectives import slow_sphere, sphere


def timed(backend, objective, cfg: OptimizerConfig, dim: int, iterations: int):
    theta0 = np.ones(dim, np.float32)
    optimizer = GradientFreeOptimizer(cfg)
    # The table is built once per process (here and in each worker), outside the timing, as
    # a long run amortises it.
    backend.evaluate(sphere, optimizer.ask(optimizer.init(np.ones(10), 0))[0])
    start = time.perf_counter()
    state = optimize(optimizer, objective, theta0, iterations, 0, backend, progress_every_s=1e9)
    return time.perf_counter() - start, state.theta


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--call-ms", type=float, default=50.0)
    parser.add_argument("--population", type=int, default=8)
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    parser.add_argument("--table", type=int, default=2**25, help="noise table entries")
    args = parser.parse_args()
    slow = functools.partial(slow_sphere, seconds=args.call_ms / 1e3)
    cases = [
        (f"{args.call_ms:.0f} ms", slow, 10_000),
        (f"{args.call_ms:.0f} ms", slow, 2_200_000),
        ("cheap", sphere, 2_200_000),
    ]
    print(
        f"es backends: K={args.population}, {args.iterations} iterations, "
        f"{args.workers} workers on {os.cpu_count()} cores"
    )
    print(
        f"{'objective':<10} {'n':>10} {'directions':<10} {'serial s':>9} {'process s':>10} "
        f"{'ray s':>7} {'process x':>10} {'ray x':>6} {'same iterates':>14}"
    )
    try:
        import ray  # noqa: F401

        ray_backend = RayBackend(args.workers)
    except ImportError:
        ray_backend = None
    with ProcessBackend(args.workers) as backend:
        for label, objective, dim in cases:
            for table in (0, args.table):
                cfg = OptimizerConfig(population=args.population, noise_table_size=table)
                serial_s, _ = timed(SerialBackend(), objective, cfg, dim, args.iterations)
                process_s, process_theta = timed(backend, objective, cfg, dim, args.iterations)
                # The workers run one BLAS thread; this process may run several, and a dot
                # product of millions of numbers then sums in another order (last bits). The
                # iterates are compared with a serial run on one thread, as the workers run.
                with threadpool_limits(1):
                    _, reference = timed(SerialBackend(), objective, cfg, dim, args.iterations)
                same = np.array_equal(reference, process_theta)
                ray_s = float("nan")
                if ray_backend is not None:
                    ray_s, ray_theta = timed(ray_backend, objective, cfg, dim, args.iterations)
                    same = same and np.array_equal(reference, ray_theta)
                print(
                    f"{label:<10} {dim:>10,} {'table' if table else 'fresh':<10} "
                    f"{serial_s:>9.2f} {process_s:>10.2f} {ray_s:>7.2f} "
                    f"{serial_s / process_s:>9.2f}x {serial_s / ray_s:>5.2f}x {same!s:>14}"
                )
    if ray_backend is not None:
        ray_backend.close()


if __name__ == "__main__":
    main()
