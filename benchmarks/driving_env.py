"""Policy steps per second of gfpas/Drive-v0 (traffic + camera) against stock highway-env.

Side by side in one run, at the same vehicle count and frequencies (policy 5 Hz, simulation
15 Hz), the same constant action, best of several interleaved rounds:
  * stock: highway-env's own `highway-v0` (its default Kinematics observation);
  * gfpas, stock traffic: our env with highway-env's Road (`domain.fast_traffic=false`);
  * gfpas: our env with the vectorised traffic of gfpas.driving.fast_traffic.
Target: gfpas ≥ 3× stock. Trajectories are identical with and without fast traffic
(tests/test_fast_traffic.py).
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import highway_env  # noqa: F401  (registers highway-v0)
import numpy as np

from gfpas.driving.domains import DomainConfig, RoadConfig
from gfpas.driving.env import DriveEnv


def steps_per_second(env, action, steps: int, seed: int) -> float:
    env.reset(seed=seed)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=20)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    stock = gym.make(
        "highway-v0",
        config={
            "action": {"type": "ContinuousAction"},
            "policy_frequency": 5,
            "simulation_frequency": 15,
            "vehicles_count": args.vehicles,
            "duration": 10_000,
        },
    )

    def ours(fast: bool, road: str) -> DriveEnv:
        settings = {
            "highway": RoadConfig(vehicles=args.vehicles, lanes=4),
            "rural": RoadConfig(vehicles=6, spacing_m=40.0, target_speed=10.0, lanes=2),
        }
        return DriveEnv(
            DomainConfig(
                roads=[road],
                conditions=["sunny"],
                road_settings=settings,
                fast_traffic=fast,
                episode_s=10_000,
            )
        )

    contenders = {
        "stock highway-v0": (stock, np.array([0.0, 0.0])),
        "gfpas highway, stock traffic": (ours(False, "highway"), np.array([0.0, 0.2, 0.0])),
        "gfpas highway": (ours(True, "highway"), np.array([0.0, 0.2, 0.0])),
        "gfpas rural, stock traffic": (ours(False, "rural"), np.array([0.0, 0.2, 0.0])),
        "gfpas rural": (ours(True, "rural"), np.array([0.0, 0.2, 0.0])),
    }
    best = dict.fromkeys(contenders, 0.0)
    for round_ in range(args.rounds):
        for name, (env, action) in contenders.items():
            best[name] = max(best[name], steps_per_second(env, action, args.steps, seed=round_))
    print(
        f"driving env: {args.vehicles} vehicles on the highway (6 on the rural loop), policy 5 Hz, "
        f"simulation 15 Hz, {args.steps} steps, best of {args.rounds}"
    )
    print(f"{'env':<30} {'steps/s':>8} {'x stock':>8}")
    for name, rate in best.items():
        print(f"{name:<30} {rate:>8.1f} {rate / best['stock highway-v0']:>8.2f}")
    print(
        f"fast traffic speedup on our env: highway "
        f"{best['gfpas highway'] / best['gfpas highway, stock traffic']:.2f}x, rural "
        f"{best['gfpas rural'] / best['gfpas rural, stock traffic']:.2f}x"
    )


if __name__ == "__main__":
    main()
