"""Finding the runs a report is built from, by their tags, in any experiment of the store:
runs made by `make reproduce-tables`, by hand or on a cluster are found alike."""

from __future__ import annotations

from collections.abc import Callable, Hashable

from mlflow.entities import Run, ViewType
from mlflow.tracking import MlflowClient


def finished_runs(client: MlflowClient, task: str, preset: str, extra: str = "") -> list[Run]:
    """FINISHED runs of `task` at `preset`, newest first (sweep parents excluded)."""
    experiments = [e.experiment_id for e in client.search_experiments(view_type=ViewType.ALL)]
    if not experiments:
        return []
    query = (
        f"tags.`gfpas.task` = '{task}' and tags.`gfpas.preset` = '{preset}' and "
        "attributes.status = 'FINISHED'" + (f" and {extra}" if extra else "")
    )
    runs = client.search_runs(
        experiments, query, order_by=["attributes.start_time DESC"], max_results=5000
    )
    return [r for r in runs if r.data.tags.get("gfpas.role") != "sweep"]


def newest_by(runs: list[Run], key: Callable[[Run], Hashable]) -> dict[Hashable, Run]:
    """The newest run (runs come newest first) for each value of `key`."""
    newest: dict[Hashable, Run] = {}
    for run in runs:
        newest.setdefault(key(run), run)
    return newest


def tag(run: Run, name: str, default: str = "") -> str:
    return run.data.tags.get(f"gfpas.{name}", default)


def search_runs(client: MlflowClient, preset: str) -> list[Run]:
    """The searches proper (and random baselines) at `preset`: not the noise ablation's."""
    return [
        r for r in finished_runs(client, "search", preset) if tag(r, "study") != "noise_ablation"
    ]
