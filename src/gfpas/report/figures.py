"""The report's plots from MLflow metric histories: the paper's Fig. 4 (reward % per episode),
cumulative crashes vs env steps, the noise ablation (Fig. 3b) and search vs random search."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mlflow.entities import Run
from mlflow.tracking import MlflowClient

from gfpas.report.plots import line_plot
from gfpas.report.runs import (
    Scope,
    best_so_far,
    by_setting_and_seed,
    finished_runs,
    metric_history,
    newest_by,
    tag,
)
from gfpas.tracking import tags as tag_names


def _moving_average(values: list[float], window: int) -> list[float]:
    cumulative = np.cumsum(np.insert(np.asarray(values, dtype=float), 0, 0.0))
    return [
        (cumulative[i + 1] - cumulative[max(0, i + 1 - window)]) / min(window, i + 1)
        for i in range(len(values))
    ]


def adaptation_figures(runs: dict, out_dir: Path, client: MlflowClient, window: int = 10):
    """The centre's reward % per iteration (the adaptation curve: each centre driven, and the
    one the safeguard kept), Fig. 4 (the perturbed
    policies' reward % per episode, averaged over `window` episodes) and crashes vs steps."""
    rewards, crashes, centre, kept = {}, {}, {}, {}
    for (model, init), run in sorted(runs.items()):
        label = f"{model}, {'w.' if init == 'demo' else 'w.o.'} demo"
        episodes, values = metric_history(client, run, "adapt_episode/reward_pct")
        rewards[label] = (episodes, _moving_average(values, window))
        centre[label] = metric_history(client, run, "adapt/centre_reward_pct")
        kept[label] = metric_history(client, run, "adapt/kept_centre_reward_pct")
        steps = dict(zip(*metric_history(client, run, "adapt/env_steps"), strict=True))
        iterations, counts = metric_history(client, run, "adapt/cumulative_crashes")
        crashes[label] = ([steps[i] for i in iterations], counts)
    return [
        line_plot(
            [
                ("centre policy's reward % (fixed target episodes)", centre),
                ("kept centre's reward % (steps taken back undone)", kept),
            ],
            "iteration",
            out_dir / "centre_reward_vs_iteration.png",
            "Adaptation curve: the centre policy in the target domain",
        ),
        line_plot(
            [(f"perturbed policies' reward % (mean of last {window} episodes)", rewards)],
            "episode",
            out_dir / "fig4_reward_per_episode.png",
            "Adaptation in the target domain",
        ),
        line_plot(
            [("cumulative crashes", crashes)],
            "environment steps",
            out_dir / "crashes_vs_steps.png",
            "Crashes over the learning lifetime",
        ),
    ]


def noise_ablation_runs(client: MlflowClient, scope: Scope) -> dict:
    runs = finished_runs(
        client, "search", scope, f"tags.`{tag_names.STUDY}` = '{tag_names.NOISE_ABLATION_STUDY}'"
    )
    return newest_by(
        runs,
        lambda r: (
            tag(r, tag_names.NOISE),
            tag(r, tag_names.ESTIMATOR),
            tag(r, tag_names.NOISE_SCALE),
        ),
    )


def noise_ablation_figure(runs: dict, path: Path, client: MlflowClient, title: str) -> Path:
    current, best = {}, {}
    for (noise, estimator, scale), run in sorted(runs.items()):
        label = f"{noise} {estimator} scale {scale}"
        current[label] = metric_history(client, run, "search_iteration/reward")
        best[label] = metric_history(client, run, "search_iteration/best_reward")
    return line_plot(
        [("reward of the controller's child", current), ("best reward so far", best)],
        "controller iteration",
        path,
        title,
    )


def search_figure(runs: list[Run], path: Path, client: MlflowClient) -> Path:
    """A panel per space and budget (their rewards are on different scales), a line per
    strategy: the best reward after each child training, each seed's newest run read over its
    resume chain; over several seeds, their mean with a band of ± the sample standard
    deviation, up to the fewest trainings a seed used, so that every point averages every
    seed."""
    panels: dict[str, dict] = {}
    for (space, budget, strategy), seeds in by_setting_and_seed(runs).items():
        series = panels.setdefault(f"best reward so far ({space}, budget {budget})", {})
        curves = [best_so_far(client, run) for run in seeds.values()]
        n = min(len(curve) for curve in curves)
        x = list(range(1, n + 1))
        if len(curves) == 1:
            series[strategy] = (x, curves[0])
            continue
        values = np.array([curve[:n] for curve in curves])
        series[f"{strategy}, mean ± sd of {len(curves)} seeds"] = (
            x,
            values.mean(axis=0).tolist(),
            values.std(axis=0, ddof=1).tolist(),
        )
    return line_plot(
        list(panels.items()) or [("best reward so far", {})],
        "child trainings used",
        path,
        "Search strategies at an equal budget of child trainings",
    )
