"""How much a member's perturbation changes the episode it drives: an adaptation run's
antithetic pairs (θ + σε and θ − σε drive the same seeded episode) against the spread between
episodes.

Where the two members of a pair differ as much as two different episodes do, the common
random numbers reduce no noise at that σ: the perturbation re-rolls the episode's outcome
(closed loop, a small change of action becomes another trajectory), and so does a step of the
centre on its fixed episodes. Reads the run's per-episode member rewards
(`adapt_episode/reward_pct`, member by member: pair j is members 2j and 2j + 1).

    python benchmarks/antithetic_pairs.py --tracking-uri sqlite:///mlflow.db --run <adapt run id>
"""

from __future__ import annotations

import argparse

import numpy as np
from mlflow.tracking import MlflowClient

from gfpas.report.runs import metric_history

# An episode driven to its time limit without a lane-change penalty scores 100 %; under this,
# it ended early (a crash) or lost reward.
FULL_REWARD_PCT = 99.5


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tracking-uri", required=True)
    parser.add_argument("--run", required=True, help="a task=adapt run id")
    args = parser.parse_args()
    client = MlflowClient(args.tracking_uri)
    run = client.get_run(args.run)
    per_member = run.data.params.get("task.episodes_per_member")
    if per_member != "1":
        raise SystemExit(f"run {args.run}: task.episodes_per_member={per_member}, this reads 1")
    _, values = metric_history(client, run, "adapt_episode/reward_pct")  # over resumes too
    rewards = np.array(values)
    if rewards.size < 4 or rewards.size % 2:
        raise SystemExit(f"run {args.run}: {rewards.size} member episodes, need pairs")
    pairs = rewards.reshape(-1, 2)
    difference = pairs[:, 0] - pairs[:, 1]
    short = pairs < FULL_REWARD_PCT
    one_short = short[:, 0] != short[:, 1]
    rows = [
        ("member episodes", f"{rewards.size}"),
        ("antithetic pairs", f"{len(pairs)}"),
        ("member reward % (mean, sd)", f"{rewards.mean():.1f}, {rewards.std(ddof=1):.1f}"),
        ("sd of the pairs' means (between episodes)", f"{pairs.mean(1).std(ddof=1):.1f}"),
        ("sd of R+ − R− (within a pair)", f"{difference.std(ddof=1):.1f}"),
        ("mean |R+ − R−|", f"{np.abs(difference).mean():.1f}"),
        ("pairs differing by > 20 points", f"{100 * np.mean(np.abs(difference) > 20):.0f} %"),
        ("pairs with one member short of 100 %", f"{100 * np.mean(one_short):.0f} %"),
        ("pairs with both short / neither", f"{100 * np.mean(short.all(1)):.0f} % / "
                                            f"{100 * np.mean(~short.any(1)):.0f} %"),
    ]  # fmt: skip
    print("| antithetic pairs | value |\n| --- | --- |")
    for name, value in rows:
        print(f"| {name} | {value} |")
    # If the pair's two episodes were independent draws, sd(R+ − R−) would be √2 times the
    # member sd; common random numbers help only as far as it is below that.
    ratio = difference.std(ddof=1) / (np.sqrt(2) * rewards.std(ddof=1))
    print(f"\nsd(R+ − R−) / (√2 · member sd) = {ratio:.2f}"
          " (1: a pair's members are as different as two independent episodes)")  # fmt: skip


if __name__ == "__main__":
    main()
