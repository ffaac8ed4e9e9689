"""The engine's own cost per iteration against the floor of drawing its random numbers.

At n = 2.2 M parameters (about the paper's large network) and K = 8 directions, one iteration
of ask + tell (objective excluded: every member scores 0) is timed next to numpy merely
drawing the K·n perturbation coordinates: with its fastest sampler for that distribution
("floor"), and with its cheapest float32 draw of any kind, uniform `random` ("uniform").
Target: engine ≤ 1.5 × floor. Then the same iteration with a shared noise table
(`optimizer.noise_table_size`, Salimans et al. 2017), whose directions are K offsets into one
table built once: target ≤ 25 ms, beside the fresh-draw engine in the same run. Prints tables;
run by `make bench`.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gfpas.es import GradientFreeOptimizer, Noise, OptimizerConfig


def best_of(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def numpy_floor(noise: Noise, rng: np.random.Generator, count: int):
    """numpy's fastest direct sampler for the distribution (float32 where numpy offers it)."""
    if noise is Noise.gaussian:
        return lambda: rng.standard_normal(count, dtype=np.float32)
    if noise is Noise.laplace:
        return lambda: rng.laplace(0.0, 1.0, size=count)  # float64 only
    return lambda: rng.integers(0, 2, size=count, dtype=np.int8)


def engine_iteration(optimizer: GradientFreeOptimizer, box: list) -> None:
    population, state = optimizer.ask(box[0])
    box[0], _ = optimizer.tell(state, population, np.zeros(len(population)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dim", type=int, default=2_200_000)
    parser.add_argument("--population", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--table", type=int, default=2**25, help="noise table entries")
    args = parser.parse_args()
    n, k = args.dim, args.population
    print(f"es engine: n={n:,} parameters, K={k} directions, best of {args.repeats}")
    rng = np.random.default_rng(0)
    uniform = best_of(lambda: rng.random(k * n, dtype=np.float32), args.repeats)
    print(
        f"{'noise':<11} {'estimator':<9} {'step':<5} {'engine ms':>10} {'floor ms':>9} "
        f"{'ratio':>6} {'uniform ms':>10} {'ratio':>6}"
    )
    for noise in Noise:
        floor = best_of(numpy_floor(noise, rng, k * n), args.repeats)
        for estimator, step in (("es", "adam"), ("es", "sgd"), ("spsa", "sgd")):
            cfg = OptimizerConfig(noise=noise, estimator=estimator, step=step, population=k)
            optimizer = GradientFreeOptimizer(cfg)
            box = [optimizer.init(np.zeros(n, np.float32), seed=0)]
            engine = best_of(lambda o=optimizer, b=box: engine_iteration(o, b), args.repeats)
            print(
                f"{noise.value:<11} {estimator:<9} {step:<5} {engine * 1e3:>10.1f} "
                f"{floor * 1e3:>9.1f} {engine / floor:>6.2f} {uniform * 1e3:>10.1f} "
                f"{engine / uniform:>6.2f}"
            )
    print(f"\nshared noise table of {args.table:,} float32 (built once; es estimator, sgd step)")
    print(f"{'noise':<11} {'fresh ms':>9} {'table ms':>9} {'speed-up':>9} {'build s':>8}")
    for noise in Noise:
        fresh_cfg = OptimizerConfig(noise=noise, step="sgd", population=k)
        table_cfg = OptimizerConfig(
            noise=noise, step="sgd", population=k, noise_table_size=args.table
        )
        times = []
        for cfg in (fresh_cfg, table_cfg):
            optimizer = GradientFreeOptimizer(cfg)
            start = time.perf_counter()
            optimizer.table()
            build = time.perf_counter() - start
            box = [optimizer.init(np.zeros(n, np.float32), seed=0)]
            times.append(best_of(lambda o=optimizer, b=box: engine_iteration(o, b), args.repeats))
        print(
            f"{noise.value:<11} {times[0] * 1e3:>9.1f} {times[1] * 1e3:>9.1f} "
            f"{times[0] / times[1]:>8.1f}x {build:>8.2f}"
        )
    print(
        "floor: numpy drawing K·n numbers of the distribution: standard_normal(float32), "
        "laplace (float64; numpy has no float32 laplace), integers(0, 2, int8).\n"
        "uniform: numpy's cheapest draw of K·n float32 numbers, random(float32)."
    )


if __name__ == "__main__":
    main()
