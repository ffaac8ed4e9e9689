"""Table 5's scene over gaps: a policy's actions, and the expert's, with a stalled car at each
gap ahead in the ego's lane at 25 m/s (gfpas.driving.scenes.stalled_car_frame), in each
weather condition of a domain. Table 5 reads one gap (18 m) in one condition (rain at night);
this says whether a policy that does not brake there brakes elsewhere.

    python tools/braking_scene.py state/bc/<hash>/last.ckpt --domain target --gaps 8,18,30,50

A manual diagnostic, not a test or a benchmark: it prints a table and writes nothing.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import gfpas.app  # registers the resolvers and schemas
from gfpas.adapt.policy import PolicyFamily
from gfpas.driving.actions import LABELS
from gfpas.driving.domains import DomainConfig
from gfpas.driving.env import as_domain
from gfpas.driving.scenes import stalled_car_env
from gfpas.models.cloning import load_policy_checkpoint
from gfpas.schema import preset_names
from gfpas.tasks.configs import REWARD_DOMAINS


def domain_config(name: str, preset: str) -> DomainConfig:
    """The domain `name` (source or target) as task=adapt composes it at `preset`."""
    with initialize_config_dir(config_dir=str(gfpas.app.CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["task=adapt", f"preset={preset}"])
    return as_domain(OmegaConf.to_container(cfg.task.bc.data[name], resolve=True))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint", type=Path, help="a BehaviouralCloning checkpoint")
    # The domains task=adapt's demonstrations describe; argparse names them for any other.
    parser.add_argument("--domain", default="target", choices=REWARD_DOMAINS)
    parser.add_argument("--preset", default="quick", choices=preset_names())
    parser.add_argument("--gaps", default="8,12,18,30,50", help="metres, comma-separated")
    args = parser.parse_args()
    gaps = [float(g) for g in args.gaps.split(",")]
    domain = domain_config(args.domain, args.preset)
    model = load_policy_checkpoint(args.checkpoint, "train it again", map_location="cpu")
    family = PolicyFamily(model, "cpu")
    weights = family.flat()
    print(f"actions ({', '.join(LABELS)}) at each gap; domain {args.domain}")
    print(f"{'condition':<20}" + "".join(f"{f'{g:g} m':>20}" for g in gaps))
    rows = {}
    for condition in domain.conditions:
        scenes = [stalled_car_env(domain, condition, gap) for gap in gaps]
        frames = np.stack([env._observe() for env in scenes])
        rows[condition] = list(family.act(np.repeat(weights[None], len(gaps), 0), frames))
        # The expert acts on the simulator's state, the same under every condition.
        rows.setdefault("expert", [env.expert_action() for env in scenes])
    for name in ["expert", *domain.conditions]:
        actions = rows[name]
        print(
            f"{name:<20}" + "".join(f"{' '.join(f'{a:+.2f}' for a in act):>20}" for act in actions)
        )


if __name__ == "__main__":
    main()
