"""`make reproduce-tables`: the paper's study end to end, then the report.

Each stage is a `python -m gfpas ...` command run with `reuse_finished=true`, so a stage (or a
sweep job) that already FINISHED with the same config in the store is reused, not rerun, and a
stage killed half-way resumes from its checkpoints. The report is always made anew: it reads
whatever the store holds now. Prints what ran, what was reused, and the
time each stage took.

    python -m gfpas.pipeline --preset smoke [override ...]

The time of each stage is written to docs/report/<preset>/timings.md under the project root
after every stage (the README quotes no timings of its own: this file is the measurement).
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from gfpas.atomic import atomic_write_text
from gfpas.tracking.git import git_commit
from gfpas.tracking.store import project_root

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


def write_timings(path: Path, preset: str, rows: list[tuple[str, str, float, str]]) -> None:
    """The stages timed so far, as markdown: what ran, its command, seconds, outcome."""
    commit, dirty = git_commit()
    lines = [
        f"# Stage timings — preset `{preset}`",
        "",
        f"Written by `python -m gfpas.pipeline --preset {preset}` on "
        f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC, code at commit `{commit[:10]}`"
        f"{' (with local changes)' if dirty else ''}, on {platform.node()} "
        f"({platform.machine()}, Python {platform.python_version()}). A stage whose runs had "
        "finished before is reused, so a rerun's times are not a fresh study's.",
        "",
        "| stage | command | seconds | outcome |",
        "| --- | --- | ---: | --- |",
        *(
            f"| {what} | `{command}` | {seconds:.0f} | {outcome} |"
            for what, command, seconds, outcome in rows
        ),
        "",
        f"Total: {sum(r[2] for r in rows) / 60:.1f} min over {len(rows)} of {len(STAGES)} stages.",
        "",
    ]
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, "\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="quick", choices=["smoke", "quick", "paper"])
    parser.add_argument("overrides", nargs="*", help="extra overrides for every stage")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    timings = Path(project_root()) / "docs" / "report" / args.preset / "timings.md"
    rows: list[tuple[str, str, float, str]] = []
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
        outcome = "done" if result.returncode == 0 else f"failed (exit code {result.returncode})"
        rows.append((what, " ".join(command[2:]), time.perf_counter() - t0, outcome))
        write_timings(timings, args.preset, rows)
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
