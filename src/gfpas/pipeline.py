"""`make reproduce-tables`: the paper's study end to end, then the report.

Each stage is a `python -m gfpas ...` command run with `reuse_finished=true`, so a stage (or a
sweep job) that already FINISHED with the same config in the store is reused, not rerun, and a
stage killed half-way resumes from its checkpoints. The report is always made anew: it reads
whatever the store holds now. Prints what ran, what was reused, and the
time each stage took.

    python -m gfpas.pipeline --preset smoke [override ...]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

# (what it is, the arguments after `python -m gfpas`)
STAGES: list[tuple[str, list[str]]] = [
    ("demonstrations (source train/val, target test)", ["task=collect"]),
    ("behavioural cloning, Table 2", ["task=bc", "model=bojarski,small,large", "-m"]),
    (
        "closed-loop evaluation of the BC policies in the source and the target, Table 2",
        ["task=evaluate", "model=bojarski,small,large", "domain=source,target", "-m"],
    ),
    (
        "small-network search and random baseline",
        ["+experiment=search_small", "task.strategy=es,random", "-m"],
    ),
    ("large-network search", ["+experiment=search_large"]),
    ("noise ablation, Fig. 3b", ["+experiment=noise_ablation", "-m"]),
    ("four-case adaptation study, Table 3", ["+experiment=four_case", "-m"]),
    ("adaptation reward settings, Tables 4-5", ["+experiment=adapt_settings", "-m"]),
    ("report", ["task=report"]),
]
# Stages whose finished runs stand for a rerun with the same config; the report does not.
NOT_REUSED = {"report"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="quick", choices=["smoke", "quick", "paper"])
    parser.add_argument("overrides", nargs="*", help="extra overrides for every stage")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    for number, (what, stage) in enumerate(STAGES, 1):
        reuse = "false" if what in NOT_REUSED else "true"
        command = [
            sys.executable,
            "-m",
            "gfpas",
            *stage,
            f"preset={args.preset}",
            f"reuse_finished={reuse}",
            *args.overrides,
        ]
        print(f"[{number}/{len(STAGES)}] {what}: {' '.join(command[2:])}", flush=True)
        t0 = time.perf_counter()
        result = subprocess.run(command)
        if result.returncode != 0:
            print(
                f"stage {number} ({what}) failed with exit code {result.returncode}; "
                "rerun the same command to resume it",
                flush=True,
            )
            return result.returncode
        print(f"[{number}/{len(STAGES)}] done in {time.perf_counter() - t0:.0f} s", flush=True)
    print(
        f"reproduce-tables ({args.preset}) done in {(time.perf_counter() - started) / 60:.1f} min",
        flush=True,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
