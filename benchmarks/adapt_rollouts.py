"""Population rollouts for adaptation: lockstep (one batched forward per step for all P
perturbed policies) and lockstep across processes, against one policy at a time.

The same P perturbed bojarski policies drive the same target-domain episodes in each mode,
alternated over rounds (best of each), and the bench checks that every mode gives the same
rewards. Prints episodes/s and the speed-ups side by side.
"""

from __future__ import annotations

import argparse
import functools
import time

import numpy as np
import torch
import yaml

from gfpas.adapt.loop import episode_jobs
from gfpas.adapt.policy import Parameterisation, Perturbation, PolicyFamily
from gfpas.adapt.rollouts import DrivingEvaluator, EnvPool, lockstep, one_at_a_time
from gfpas.app import CONF_DIR
from gfpas.driving.env import as_domain
from gfpas.es.backends import ProcessBackend, candidates
from gfpas.es.engine import Population
from gfpas.models.arch import ArchSpec
from gfpas.models.cloning import BehaviouralCloning


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--model", default="bojarski")
    parser.add_argument("--population", type=int, default=8, help="P perturbed policies")
    parser.add_argument("--episode-s", type=float, default=8.0)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scale", type=float, default=0.01, help="Laplace perturbation scale")
    # The straight highway by default: a policy that barely steers stays on it to the end.
    parser.add_argument("--roads", nargs="+", default=["highway"], choices=["highway", "rural"])
    args = parser.parse_args()

    spec = ArchSpec.from_dict(
        yaml.safe_load((CONF_DIR / "model" / f"{args.model}.yaml").read_text())
    )
    torch.manual_seed(0)
    model = BehaviouralCloning(spec.to_dict(), [127.5] * 3, [64.0] * 3)
    # A policy that drives straight at light throttle (head: zero weights, bias (0, 0.3, 0)),
    # so its perturbations drive for a while: the bench then times driving, not resets.
    head = [m for m in model.net.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
        head.weight.zero_()
        head.bias.copy_(torch.tensor([0.0, 0.3, 0.0]))
    family = PolicyFamily(model)
    rng = np.random.default_rng(0)
    # The members: the policy ± Laplace(0, scale) directions, as a population of the engine,
    # so the process workers form them from shared memory as task=adapt's do.
    parameterisation = Parameterisation.of(family, Perturbation.absolute)
    directions = rng.laplace(0, args.scale, (args.population // 2, family.dim)).astype(np.float32)
    population = Population(
        np.zeros(family.dim, np.float32), directions, 1.0, np.zeros(args.population)
    )
    members = range(args.population)
    weights = parameterisation.weights(candidates(population.center, population, members))
    target = yaml.safe_load((CONF_DIR / "domain" / "target.yaml").read_text())
    target.pop("defaults")
    domains = {"target": as_domain({**target, "episode_s": args.episode_s, "roads": args.roads})}
    jobs = [episode_jobs(int(s), ("target",), 1) for s in rng.integers(0, 2**31, args.population)]
    envs = EnvPool(domains)
    pool = ProcessBackend(
        args.workers, functools.partial(DrivingEvaluator, family, parameterisation, domains)
    )
    modes = {
        "one at a time": lambda: one_at_a_time(family, weights, jobs, envs),
        "lockstep": lambda: lockstep(family, weights, jobs, envs),
        f"lockstep x{args.workers} processes": lambda: pool.evaluate_chunks(
            population.center, population, jobs
        ),
    }
    best = dict.fromkeys(modes, float("inf"))
    rewards = {}
    try:
        modes[f"lockstep x{args.workers} processes"]()  # start the workers before timing
        for _ in range(args.rounds):
            for name, drive in modes.items():
                started = time.perf_counter()
                episodes = drive()
                best[name] = min(best[name], time.perf_counter() - started)
                rewards[name] = [e.reward for member in episodes for e in member]
    finally:
        pool.close()
    steps = sum(
        e.counters.steps for member in one_at_a_time(family, weights, jobs, envs) for e in member
    )
    reference = best["one at a time"]
    print(
        f"{args.model} ({family.dim:,} weights), P={args.population}, {steps} env steps, "
        f"best of {args.rounds}"
    )
    print(f"{'mode':<28} {'seconds':>8} {'steps/s':>8} {'speed-up':>9} same rewards")
    for name in modes:
        same = rewards[name] == rewards["one at a time"]
        print(
            f"{name:<28} {best[name]:8.2f} {steps / best[name]:8.1f} "
            f"{reference / best[name]:8.2f}x {same}"
        )
        if not same:
            raise SystemExit(f"{name} drove differently from one policy at a time")


if __name__ == "__main__":
    main()
