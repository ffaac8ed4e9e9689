"""Start-up: how long `python -m gfpas --help` and `task=describe model=large` take, best of a
few runs each, in fresh interpreters (what a user waits for before any work starts).

    python benchmarks/start_up.py [--runs 3]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

COMMANDS = {
    "--help": ["--help"],
    "task=describe model=large": ["task=describe", "model=large"],
}


def best_of(arguments: list[str], runs: int) -> float:
    best = float("inf")
    for _ in range(runs):
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "gfpas", *arguments], check=True, capture_output=True)
        best = min(best, time.perf_counter() - started)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    print(f"{'command':<44} {'seconds':>8}  (best of {args.runs})")
    for name, arguments in COMMANDS.items():
        print(f"{'python -m gfpas ' + name:<44} {best_of(arguments, args.runs):8.2f}")


if __name__ == "__main__":
    main()
