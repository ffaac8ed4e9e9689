"""How far a perturbation moves a trained policy's actions, and how far one update moves its
weights, for the paper's raw noise and for task=adapt's layer-relative noise.

For each setting, K perturbed copies of a BC checkpoint act on validation frames of the
demonstrations it was trained on; the table gives the mean |Δaction| as a percentage of each
action's range (steering 2, throttle 1, brake 1). The last columns give the RMS move of
every weight in one update relative to its layer's weight RMS (Adam's first step is ±a on
every weight whatever the estimate; SGD on centred ranks moves in proportion to it).

    python benchmarks/perturbation_size.py --checkpoint state/bc/<hash>/last.ckpt \
        --dataset data/demos/<hash>
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
import yaml

from gfpas.adapt.policy import Parameterisation, Perturbation, PolicyFamily
from gfpas.app import CONF_DIR
from gfpas.driving.dataset import DemoSplit
from gfpas.es.config import OptimizerConfig
from gfpas.es.engine import GradientFreeOptimizer
from gfpas.models.cloning import BehaviouralCloning

RANGES = np.array([2.0, 1.0, 1.0])


def _optimizer(name: str, **changes) -> OptimizerConfig:
    data = yaml.safe_load((CONF_DIR / "optimizer" / f"{name}.yaml").read_text())
    data.pop("defaults", None)
    return OptimizerConfig(**{**data, **changes})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--frames", type=int, default=64)
    parser.add_argument("--population", type=int, default=4)
    args = parser.parse_args()

    torch.set_num_threads(1)
    model = BehaviouralCloning.load_from_checkpoint(args.checkpoint, weights_only=True)
    family = PolicyFamily(model)
    split = DemoSplit(args.dataset, "val")
    index = np.linspace(0, len(split) - 1, args.frames).astype(int)
    frames = np.stack([split[int(i)][0] for i in index])
    scales = family.layer_scales()
    settings = {
        "paper: Laplace(0, 0.07) absolute, Adam": (
            _optimizer("laplace", population=args.population),
            Perturbation.absolute,
        ),
        "Laplace(0, 0.1) layer-relative, Adam": (
            _optimizer("laplace", population=args.population, scale=0.1),
            Perturbation.layer_relative,
        ),
        "laplace_layer: 0.1 layer-relative, SGD ranks": (
            _optimizer("laplace_layer", population=args.population),
            Perturbation.layer_relative,
        ),
    }
    print(f"{args.checkpoint}: {family.dim:,} weights, {args.frames} validation frames")
    print(
        f"{'perturbation':<48} {'Δsteer %':>9} {'Δthrottle %':>12} {'Δbrake %':>9} "
        f"{'update / layer RMS':>19}"
    )
    for name, (cfg, perturbation) in settings.items():
        parameterisation = Parameterisation.of(family, perturbation)
        optimizer = GradientFreeOptimizer(cfg)
        state = optimizer.init(np.zeros(family.dim, np.float32), seed=0)
        population, _ = optimizer.ask(state)
        centre = family.act(np.repeat(parameterisation.origin[None], len(frames), axis=0), frames)
        moved = []
        for j in range(len(population)):
            weights = parameterisation.weights(population.candidate(j))
            actions = family.act(np.repeat(weights[None], len(frames), axis=0), frames)
            moved.append(np.abs(actions - centre).mean(axis=0) / RANGES)
        moved = 100 * np.mean(moved, axis=0)
        # One update on random values (ranks are a permutation): how far the weights move,
        # in units of each weight's layer RMS.
        values = np.random.default_rng(1).permutation(len(population)).astype(float)
        stepped, _ = optimizer.tell(state, population, values)
        move = parameterisation.scale * stepped.theta / scales
        print(
            f"{name:<48} {moved[0]:9.2f} {moved[1]:12.2f} {moved[2]:9.2f} "
            f"{np.sqrt(np.mean(move**2)):19.4f}"
        )


if __name__ == "__main__":
    main()
