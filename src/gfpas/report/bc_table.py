"""Table 2: behavioural cloning of each model, our figures beside the paper's."""

from __future__ import annotations

from pathlib import Path

import yaml
from mlflow.entities import Run
from mlflow.tracking import MlflowClient


def paper_results(path: str | Path) -> dict:
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(
            f"paths.paper_results={str(path)!r} does not exist: it should point at "
            "shared/reference/paper_results.yaml"
        )
    return yaml.safe_load(path.read_text())


def latest_bc_runs(client: MlflowClient, preset: str) -> dict[str, Run]:
    """The newest FINISHED task=bc run of each model at `preset`, found by its tags."""
    experiment = client.get_experiment_by_name("bc")
    if experiment is None:
        return {}
    runs = client.search_runs(
        [experiment.experiment_id],
        f"tags.`gfpas.task` = 'bc' and tags.`gfpas.preset` = '{preset}' and "
        "attributes.status = 'FINISHED'",
        order_by=["attributes.start_time DESC"],
    )
    latest: dict[str, Run] = {}
    for run in runs:
        latest.setdefault(run.data.tags["gfpas.model"], run)
    return latest


def _fmt(value, spec: str = ".4f") -> str:
    return "–" if value is None else format(value, spec)


def table2_markdown(runs: dict[str, Run], paper: dict, preset: str, commit: str) -> str:
    reference = paper["bc_results"]
    lines = [
        f"### Table 2 — behavioural cloning (preset `{preset}`, commit `{commit[:10]}`)",
        "",
        "Total MSE = steering + throttle + brake. Ours: highway-env demonstrations (train/val from",
        "the source conditions, test from the held-out target conditions); the paper's: GTA V,",
        "2,267,662 frames. Closed-loop columns: episodes driven by the network in `domain`.",
        "",
        "| model | params | train | val | test | paper params | paper train | paper val "
        "| paper test | crashes/km | lane viol./km | reward % | run |",
        "| --- " + "| ---: " * 11 + "| --- |",
    ]
    for model in sorted(runs, key=lambda m: (m not in reference, m)):
        m = runs[model].data.metrics
        p = reference.get(model, {})
        lines.append(
            f"| {model} | {int(m['bc/params']):,} | {_fmt(m.get('bc/train_total_mse'))} "
            f"| {_fmt(m.get('bc/val_total_mse_min'))} | {_fmt(m.get('bc/test_total_mse'))} "
            f"| {_fmt(p.get('params'), ',')} | {_fmt(p.get('train'), '.3f')} "
            f"| {_fmt(p.get('val'), '.3f')} | {_fmt(p.get('test'), '.3f')} "
            f"| {_fmt(m.get('bc/eval_crashes_per_km'), '.2f')} "
            f"| {_fmt(m.get('bc/eval_lane_violations_per_km'), '.2f')} "
            f"| {_fmt(m.get('bc/eval_reward_pct'), '.1f')} | `{runs[model].info.run_id[:8]}` |"
        )
    if "note" in reference:
        lines += ["", f"Paper note: {reference['note']}."]
    return "\n".join(lines) + "\n"
