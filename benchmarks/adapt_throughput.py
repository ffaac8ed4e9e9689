"""Adaptation throughput: whole iterations of the adaptation loop (the centre's fixed episodes,
the 2K perturbed policies' episodes, the optimizer's step, the checkpoint), in episodes per
minute, for each way of driving the population, side by side in one run.

The policy is bojarski with a head that drives straight at light throttle, perturbed in units
of each layer's weight RMS (task=adapt's default), on the target domain's highway; every mode
drives the same episodes, and the bench checks they earn the same centre rewards.
"""

from __future__ import annotations

import argparse
import functools
import tempfile
import time

import numpy as np
import torch
import yaml

from gfpas.adapt.config import ConvergenceConfig, SafeguardConfig
from gfpas.adapt.loop import AdaptPlan, adapt
from gfpas.adapt.policy import Parameterisation, Perturbation, PolicyFamily
from gfpas.adapt.rollouts import DrivingEvaluator
from gfpas.app import CONF_DIR
from gfpas.driving.env import as_domain
from gfpas.es.backends import ProcessBackend, SerialBackend
from gfpas.es.checkpoint import Checkpointer
from gfpas.es.config import OptimizerConfig
from gfpas.es.engine import GradientFreeOptimizer
from gfpas.models.arch import ArchSpec
from gfpas.models.cloning import BehaviouralCloning


def _config(group: str, name: str) -> dict:
    data = yaml.safe_load((CONF_DIR / group / f"{name}.yaml").read_text())
    data.pop("defaults", None)
    return data


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--model", default="bojarski")
    parser.add_argument("--iterations", type=int, default=2)
    parser.add_argument("--centre-episodes", type=int, default=4)
    parser.add_argument("--episode-s", type=float, default=8.0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()

    torch.manual_seed(0)
    spec = ArchSpec.from_dict(_config("model", args.model))
    model = BehaviouralCloning(spec.to_dict(), [127.5] * 3, [64.0] * 3)
    head = [m for m in model.net.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
        head.weight.mul_(0.01)
        head.bias.copy_(torch.tensor([0.0, 0.3, 0.0]))
    family = PolicyFamily(model)
    parameterisation = Parameterisation.of(family, Perturbation.layer_relative)
    optimizer_cfg = OptimizerConfig(**_config("optimizer", "laplace_layer"))
    target = _config("domain", "target")
    domains = {"target": as_domain({**target, "episode_s": args.episode_s, "roads": ["highway"]})}
    plan = AdaptPlan(
        ("target",),
        1,
        args.centre_episodes,
        args.iterations,
        ConvergenceConfig(),
        False,
        SafeguardConfig(),
    )

    def setup(together: bool) -> functools.partial:
        return functools.partial(DrivingEvaluator, family, parameterisation, domains, together)

    # The three ways task=adapt can drive (task.rollout, evaluation.backend), each backend
    # started (its workers spawned) before the timing.
    modes = {
        "one at a time": SerialBackend(setup(False)),
        "lockstep": SerialBackend(setup(True)),
        f"lockstep x{args.workers} processes": ProcessBackend(args.workers, setup(True)),
    }
    best = dict.fromkeys(modes, float("inf"))
    results = {}
    try:
        modes[f"lockstep x{args.workers} processes"].evaluate_chunks(
            np.zeros(family.dim, np.float32), None, [[]] * args.workers
        )
        for _ in range(args.rounds):
            for name, backend in modes.items():
                with tempfile.TemporaryDirectory() as state_dir:
                    started = time.perf_counter()
                    _, lifetime = adapt(
                        GradientFreeOptimizer(optimizer_cfg),
                        family.dim,
                        backend,
                        plan,
                        0,
                        Checkpointer(state_dir),
                        progress_every_s=1e9,
                    )
                    best[name] = min(best[name], time.perf_counter() - started)
                results[name] = lifetime
    finally:
        for backend in modes.values():
            backend.close()
    reference = results["one at a time"]
    episodes = reference.counters.episodes
    print(
        f"{args.model} ({family.dim:,} weights), {args.iterations} iterations of "
        f"{2 * optimizer_cfg.population} members + {args.centre_episodes} centre episodes "
        f"+ the paired safeguard's {2 * args.centre_episodes} after the first "
        f"({episodes} episodes, {reference.counters.steps} env steps), best of {args.rounds}"
    )
    print(f"{'mode':<28} {'seconds':>8} {'episodes/min':>13} {'speed-up':>9} same centre")
    for name in modes:
        same = np.allclose(results[name].centre_rewards, reference.centre_rewards)
        print(
            f"{name:<28} {best[name]:8.2f} {60 * episodes / best[name]:13.1f} "
            f"{best['one at a time'] / best[name]:8.2f}x {same}"
        )
        if not same:
            raise SystemExit(f"{name} drove differently from one policy at a time")


if __name__ == "__main__":
    main()
