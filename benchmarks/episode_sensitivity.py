"""How far a tiny change of a policy's weights changes the episodes it drives: a BC checkpoint
drives N seeded episodes of a domain twice (the same seeds must give the same episodes), then
once more with its output layer's weights each multiplied by 1 + r·N(0, 1).

Where the third row differs from the first two, the closed loop turned a change of r (a
fraction of each weight) into other outcomes: the centre's fixed episodes of task=adapt then
give no steadier a measure of a step than fresh ones (docs/adaptation.md).

    python benchmarks/episode_sensitivity.py --checkpoint state/bc/<hash>/last.ckpt \
        [--domain target] [--episodes 8] [--relative 1e-3]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from gfpas.adapt.policy import PolicyFamily
from gfpas.app import CONF_DIR
from gfpas.models.cloning import BehaviouralCloning, load_policy_checkpoint
from gfpas.models.closed_loop import drive_policy


def rewards(model: BehaviouralCloning, domain: dict, episodes: int) -> list[float]:
    driven = drive_policy(model, domain, episodes, seed=0, progress_every_s=1e9).episodes
    return [round(episode.reward_pct, 2) for episode in driven]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True, type=Path)
    parser.add_argument("--domain", default="target")
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--relative", type=float, default=1e-3)
    args = parser.parse_args()
    torch.set_num_threads(1)  # one thread: the sums of a forward pass in one order
    model = load_policy_checkpoint(args.checkpoint, "train it again (task=bc)").eval()
    domain = OmegaConf.to_container(OmegaConf.load(CONF_DIR / "domain" / f"{args.domain}.yaml"))
    domain.pop("defaults", None)
    rows = [("the policy", rewards(model, domain, args.episodes))]
    rows.append(("the policy again", rewards(model, domain, args.episodes)))
    # The output layer as task.last_layers=1 adapts it.
    family = PolicyFamily(model)
    weights, last = family.flat(), family.in_last_layers(1)
    noise = np.random.default_rng(0).standard_normal(int(last.sum()))
    weights[last] *= (1 + args.relative * noise).astype(np.float32)
    family.load(weights)
    rows.append(
        (f"output layer × (1 + {args.relative:g}·N(0, 1))", rewards(model, domain, args.episodes))
    )
    print(f"| {args.episodes} {args.domain} episodes | reward % per episode |\n| --- | --- |")
    for name, values in rows:
        print(f"| {name} | {', '.join(f'{v:g}' for v in values)} |")
    changed = sum(a != b for a, b in zip(rows[0][1], rows[2][1], strict=True))
    print(f"\nthe same seeds, the same episodes: {rows[0][1] == rows[1][1]}; "
          f"the tiny change changed {changed} of {args.episodes}")  # fmt: skip


if __name__ == "__main__":
    main()
