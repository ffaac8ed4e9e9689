"""The noise of a search child's R1: a few fixed architectures, each trained as the search
trains its children (`+experiment=search_small` at --preset: the same frames, epochs, batch
and learning rate) with several training seeds on one dataset, the R1 of each seed and their
mean ± sample sd. The search scores each child once, at the run's seed, so two children whose
R1 differ by less than this sd are not told apart by one training.

Records go to the search's child cache (state/search/children), so a child the search trained
at seed 0 is read, not trained again, and a rerun costs nothing.

    python benchmarks/child_r1_noise.py [--preset quick] [--seeds 3] \
        [--models tiny,small,bojarski,quick_searched_small_random]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from gfpas.app import CONF_DIR
from gfpas.demonstrations import ensure_dataset
from gfpas.models.arch import ArchSpec
from gfpas.models.data import DemoDataModule, channel_statistics
from gfpas.schema import preset_names
from gfpas.search.children import ChildTrainer


def model_spec(name: str) -> ArchSpec:
    return ArchSpec.from_dict(yaml.safe_load((CONF_DIR / "model" / f"{name}.yaml").read_text()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="quick", choices=preset_names())
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument(
        "--models",
        default="tiny,small,bojarski,quick_searched_small_random",
        help="comma-separated configs in conf/model",
    )
    args = parser.parse_args()
    if args.seeds < 2:
        parser.error(f"--seeds={args.seeds} is not allowed: an sd needs at least 2")
    known = sorted(path.stem for path in (CONF_DIR / "model").glob("*.yaml"))
    unknown = sorted(set(args.models.split(",")) - set(known))
    if unknown:
        parser.error(f"--models: unknown {unknown}; allowed: {', '.join(known)}")
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(
            config_name="config",
            overrides=["+experiment=search_small", f"preset={args.preset}"],
        )
    child_cfg = OmegaConf.to_object(cfg.task.child)
    # One dataset (the search's at seed 0); the training seed alone varies.
    root = ensure_dataset(cfg.task.data, cfg.seed, cfg.paths.data_dir, cfg.progress_every_s)
    stats = channel_statistics(DemoDataModule(root).splits["train"], seed=cfg.seed)
    cache_dir = Path(cfg.paths.state_dir) / "search" / "children"
    trainers = [ChildTrainer(root, stats, child_cfg, cache_dir, seed) for seed in range(args.seeds)]
    print(
        f"R1 of fixed children at preset={args.preset} ({child_cfg.train_frames} train / "
        f"{child_cfg.val_frames} val frames, {child_cfg.epochs} epochs), dataset {root.name}, "
        f"training seeds 0-{args.seeds - 1}"
    )
    print(f"{'model':<28} {'params':>9} {'R1 per seed':<32} {'mean':>9} {'sd':>8} {'s':>6}")
    sds = []
    for name in args.models.split(","):
        spec = model_spec(name)
        started = time.perf_counter()
        records = [trainer.train(spec)[0] for trainer in trainers]
        values = np.array([record.r1 for record in records])
        sds.append(values.std(ddof=1))
        print(
            f"{name:<28} {records[0].params:>9,} "
            f"{' '.join(f'{v:.5f}' for v in values):<32} {values.mean():>9.5f} "
            f"{sds[-1]:>8.5f} {time.perf_counter() - started:>6.0f}"
        )
    print(f"mean sd over the models: {np.mean(sds):.5f}")


if __name__ == "__main__":
    main()
