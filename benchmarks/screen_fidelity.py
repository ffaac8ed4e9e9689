"""How well a successive-halving screen (task.halving) ranks the search's children: from the
child cache, each child trained in full (`--epochs`, the preset's child epochs) and its R1 had
it stopped after s epochs. A child's training is seeded and its learning rate constant, so a
training of s epochs is the first s epochs of the full one; the script checks that on the
children the cache holds both ways (a screen's record beside the full one).

Per screen length s: the Spearman rank correlation between the screened R1 and the full R1
over the children, and, of the best quarter by full R1, the fraction that the screened R1 puts
in its best quarter too (what a screen of keep 0.25 would promote, were all the children
screened at once).

    python benchmarks/screen_fidelity.py [--cache state/search/children] [--epochs 4]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from gfpas.models.cloning import r1


def ranks(values: np.ndarray) -> np.ndarray:
    """Ranks from 0 (ties broken by order: R1s of trained children are continuous)."""
    order = np.argsort(values, kind="stable")
    out = np.empty(len(values))
    out[order] = np.arange(len(values))
    return out


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.corrcoef(ranks(a), ranks(b))[0, 1])


def top_quarter_recall(screened: np.ndarray, full: np.ndarray) -> float:
    k = max(1, len(full) // 4)
    best_full = set(np.argsort(-full)[:k])
    best_screened = set(np.argsort(-screened)[:k])
    return len(best_full & best_screened) / k


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", type=Path, default=Path("state/search/children"))
    parser.add_argument("--epochs", type=int, default=4)
    parser.add_argument(
        "--min-r1", type=float, default=-0.1, help="leave out children whose full R1 is below"
    )
    args = parser.parse_args()
    records = [json.loads(path.read_text())["record"] for path in sorted(args.cache.glob("*.json"))]
    full = [r for r in records if len(r["val_total"]) == args.epochs and r["r1"] >= args.min_r1]
    short = [r for r in records if len(r["val_total"]) < args.epochs]
    by_arch = {r["arch"]: r for r in full}
    # A screen's record beside a full record of the same architecture: of one training (same
    # dataset and seed) where its epochs equal the full one's first epochs. An architecture may
    # be in the cache for several datasets, so the equal pairs are counted, not assumed.
    gaps = [
        max(
            abs(a - b)
            for a, b in zip(s["val_total"], by_arch[s["arch"]]["val_total"], strict=False)
        )
        for s in short
        if s["arch"] in by_arch
    ]
    same = sum(gap < 1e-6 for gap in gaps)
    print(
        f"{len(full)} children trained {args.epochs} epochs with R1 >= {args.min_r1} in "
        f"{args.cache}; {len(gaps)} screens of them in the cache, {same} equal to the first "
        f"epochs of a full training (to 1e-6)"
    )
    if len(full) < 4:
        print("too few children to rank")
        return
    final = np.array([r["r1"] for r in full])
    print("| screen epochs | Spearman with the full R1 | best quarter kept |")
    print("| ---: | ---: | ---: |")
    for s in range(1, args.epochs):
        screened = np.array([r1(r["val_total"][:s]) for r in full])
        print(
            f"| {s} | {spearman(screened, final):.3f} | {top_quarter_recall(screened, final):.2f} |"
        )


if __name__ == "__main__":
    main()
