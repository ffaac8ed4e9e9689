"""Speedup of the process backend over the serial one on an objective costing ≥ 50 ms a call.

Both run the same iterations of the same optimizer from the same seed (their iterates are
compared too); the pool is started and warmed before timing. Target: ≥ 1.8× on 2 cores.
"""

from __future__ import annotations

import argparse
import functools
import os
import time

import numpy as np

from gfpas.es import GradientFreeOptimizer, OptimizerConfig, ProcessBackend, SerialBackend, optimize
from gfpas.es.objectives import slow_sphere


def timed(backend, objective, args) -> tuple[float, np.ndarray]:
    optimizer = GradientFreeOptimizer(OptimizerConfig(population=args.population))
    theta0 = np.ones(args.dim, np.float32)
    start = time.perf_counter()
    state = optimize(
        optimizer, objective, theta0, args.iterations, 0, backend, progress_every_s=1e9
    )
    return time.perf_counter() - start, state.theta


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--call-ms", type=float, default=50.0)
    parser.add_argument("--population", type=int, default=8)
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--dim", type=int, default=10_000)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    args = parser.parse_args()
    objective = functools.partial(slow_sphere, seconds=args.call_ms / 1e3)
    serial_s, serial_theta = timed(SerialBackend(), objective, args)
    with ProcessBackend(args.workers) as backend:
        backend.evaluate(
            objective,
            GradientFreeOptimizer(OptimizerConfig(population=args.workers)).ask(
                GradientFreeOptimizer(OptimizerConfig()).init(np.ones(args.dim), 0)
            )[0],
        )  # start and warm the workers
        process_s, process_theta = timed(backend, objective, args)
    calls = args.iterations * 2 * args.population
    print(
        f"es backends: {calls} calls of {args.call_ms:.0f} ms, n={args.dim:,}, "
        f"{args.workers} workers on {os.cpu_count()} cores"
    )
    print(f"{'backend':<8} {'seconds':>8} {'per iter s':>10}")
    print(f"{'serial':<8} {serial_s:>8.2f} {serial_s / args.iterations:>10.3f}")
    print(f"{'process':<8} {process_s:>8.2f} {process_s / args.iterations:>10.3f}")
    print(
        f"speedup process/serial: {serial_s / process_s:.2f}x; same iterates: "
        f"{np.array_equal(serial_theta, process_theta)}"
    )


if __name__ == "__main__":
    main()
