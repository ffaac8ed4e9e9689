"""`make reproduce-tables`: the paper's study end to end, then the report.

Each stage is a `python -m gfpas ...` command run with `reuse_finished=true`, so a stage (or a
sweep job) that already FINISHED with the same config in the store is reused, not rerun, and a
stage killed half-way resumes from its checkpoints. The report is always made anew: it reads
whatever the store holds now. Prints what ran, what was reused, and the
time each stage took.

    python -m gfpas.pipeline --preset smoke [--networks searched|shipped] [--search-seeds N]
                             [override ...]

The time of each stage is written to docs/report/<preset>/timings.md under the project root
after every stage (the README quotes no timings of its own: this file is the measurement).
"""

from __future__ import annotations

import argparse
import platform
import signal
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from gfpas.atomic import atomic_write_text
from gfpas.schema import preset_names
from gfpas.tracking.git import git_commit
from gfpas.tracking.store import project_root

# The configs that are the paper's small and large networks: the two searches' exports (the
# paper's flow: its small and large networks are the searched ones), or the shipped stand-ins.
NETWORKS = {
    "searched": {"small": "searched_small_es", "large": "searched_large_es"},
    "shipped": {"small": "small", "large": "large"},
}

# Seeds of the search comparison (es, random search and evolution, mean ± sd over seeds): one
# seed cannot say which strategy is ahead, since R1 itself varies with the seed of the
# children's training. smoke's two are the fewest that give a spread; every other preset runs
# three. At quick the es and random runs of seed 0 read the first stage's children from the
# cache, and seeds 1 and 2 cost 1-2 h more on a 2-core machine
# (docs/report/quick/timings.md): SEARCH_SEEDS=1 skips them.
SEARCH_SEEDS = {"smoke": 2}
DEFAULT_SEARCH_SEEDS = 3


def stages(networks: str = "searched", search_seeds: int = 1) -> list[tuple[str, list[str]]]:
    """The study's stages, each as (what it is, the arguments after `python -m gfpas`): the
    searches first, so that with `networks=searched` behavioural cloning (Table 2) and the
    adaptation studies (Tables 3-5) use the networks they exported. The comparison of search
    strategies over `search_seeds` seeds exports nothing; at seed 0 its es and random runs
    decode the children the first stage trained, read from the shared child cache."""
    small, large = NETWORKS[networks]["small"], NETWORKS[networks]["large"]
    models = f"bojarski,{small},{large}"
    seeds = ",".join(str(seed) for seed in range(search_seeds))
    return [
        ("demonstrations (source train/val, target test)", ["task=collect"]),
        (
            "small-network search and random baseline",
            ["+experiment=search_small", "task.strategy=es,random", "-m"],
        ),
        ("large-network search", ["+experiment=search_large"]),
        ("behavioural cloning, Table 2", ["task=bc", f"model={models}", "-m"]),
        (
            "closed-loop evaluation of the BC policies in the source and the target, Table 2",
            ["task=evaluate", f"model={models}", "domain=source,target", "-m"],
        ),
        (
            "four-case adaptation study, Table 3",
            ["+experiment=four_case", f"model=bojarski,{large}", "-m"],
        ),
        (
            "adaptation reward settings, Tables 4-5",
            ["+experiment=adapt_settings", f"model={large}", "-m"],
        ),
        (
            f"small-network search strategies over {search_seeds} "
            f"seed{'s' if search_seeds > 1 else ''} (es, random, evolution)",
            [
                "+experiment=search_small",
                "task.strategy=es,random,evolution",
                f"seed={seeds}",
                "task.export_name=null",
                "-m",
            ],
        ),
        # Last of the studies: it depends on none of the others, and takes longest at quick.
        ("noise ablation, Fig. 3b", ["+experiment=noise_ablation", "-m"]),
        ("report", ["task=report"]),
    ]


# Stages whose finished runs stand for a rerun with the same config; the report does not.
NOT_REUSED = {"report"}

# What the pipeline passes on to the stage it runs rather than acting on itself.
FORWARDED_SIGNALS = (signal.SIGTERM, signal.SIGINT)


def run_stage(command: list[str]) -> tuple[int, str | None]:
    """Run one stage's command to its end; its exit code (128 + N for a stage ended by signal
    N), and the name of the signal passed on to it (None if none was).

    A SIGTERM or SIGINT to the pipeline is passed on to the stage, and the pipeline waits for
    it: the stage marks its run KILLED and keeps its checkpoints, so the next
    `make reproduce-tables` resumes it (a stage left running by a killed pipeline would hold
    its state directory; one killed outright, as `subprocess.run` does on Ctrl-C, would leave
    its run RUNNING). The stage stays in the pipeline's process group, so a terminal's Ctrl-C
    reaches it directly as well; a second delivery while it stops is ignored
    (gfpas.termination).
    """
    forwarded: list[str] = []
    process: subprocess.Popen | None = None

    def forward(signum: int, frame: object) -> None:
        forwarded.append(signal.Signals(signum).name)
        if process is not None:
            process.send_signal(signum)

    # The handlers first: a signal in between would end the pipeline with its stage running.
    previous = {sig: signal.signal(sig, forward) for sig in FORWARDED_SIGNALS}
    try:
        process = subprocess.Popen(command)
        if forwarded:
            process.send_signal(signal.Signals[forwarded[0]])
        returncode = process.wait()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    # Read after the handlers are restored: a signal up to then is not lost.
    return (128 - returncode if returncode < 0 else returncode), (
        forwarded[0] if forwarded else None
    )


def write_timings(
    path: Path, preset: str, rows: list[tuple[str, str, float, str]], total: int
) -> None:
    """The stages timed so far (of `total`), as markdown: what ran, its command, seconds,
    outcome."""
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
        f"Total: {sum(r[2] for r in rows) / 60:.1f} min over {len(rows)} of {total} stages.",
        "",
    ]
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, "\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="quick", choices=preset_names())
    parser.add_argument(
        "--networks",
        default="searched",
        choices=sorted(NETWORKS),
        help="the paper's small and large networks: the searches' exports (searched) or the "
        "shipped stand-ins conf/model/small.yaml and large.yaml (shipped)",
    )
    parser.add_argument(
        "--search-seeds",
        type=int,
        help="seeds of the comparison of search strategies (default: "
        + ", ".join(f"{preset} {seeds}" for preset, seeds in SEARCH_SEEDS.items())
        + f", any other preset {DEFAULT_SEARCH_SEEDS})",
    )
    parser.add_argument("overrides", nargs="*", help="extra overrides for every stage")
    args = parser.parse_args(argv)
    search_seeds = (
        SEARCH_SEEDS.get(args.preset, DEFAULT_SEARCH_SEEDS)
        if args.search_seeds is None
        else args.search_seeds
    )
    if search_seeds < 1:
        parser.error(f"--search-seeds={search_seeds} is not allowed: give an integer >= 1")
    started = time.perf_counter()
    timings = Path(project_root()) / "docs" / "report" / args.preset / "timings.md"
    rows: list[tuple[str, str, float, str]] = []
    study = stages(args.networks, search_seeds)
    for number, (what, stage) in enumerate(study, 1):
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
        print(f"[{number}/{len(study)}] {what}: {' '.join(command[2:])}", flush=True)
        t0 = time.perf_counter()
        returncode, stopped_by = run_stage(command)
        ended = f"stopped by {stopped_by}" if stopped_by else "failed"
        outcome = f"{ended} (exit code {returncode})" if returncode or stopped_by else "done"
        rows.append((what, " ".join(command[2:]), time.perf_counter() - t0, outcome))
        write_timings(timings, args.preset, rows, len(study))
        # A stage signalled as it finished may exit 0: the pipeline stops there all the same.
        if returncode != 0 or stopped_by:
            print(
                f"stage {number} ({what}) {ended} with exit code {returncode}; "
                "rerun the same command to resume it",
                flush=True,
            )
            return returncode or 1
        print(f"[{number}/{len(study)}] done in {time.perf_counter() - t0:.0f} s", flush=True)
    print(
        f"reproduce-tables ({args.preset}) done in {(time.perf_counter() - started) / 60:.1f} min",
        flush=True,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
