"""task=report: the paper's tables and plots from the MLflow store, ours beside the paper's.

Runs are found by their tags (task, preset, model, init, reward setting, study), in any
experiment, so the report also covers runs made by hand or on a cluster. It reads the runs of
`seed` (the study's) only, but for the comparison of search strategies, which reads every
seed's. Writes report.md (markdown tables + plots), tables.tex (LaTeX) and the PNGs into
`task.output_dir`, and logs them as the artifacts of a run in experiment `report`, browsable
in the UI beside the runs they were built from.
"""

from __future__ import annotations

import logging
from datetime import UTC, datetime
from pathlib import Path

import mlflow
from mlflow.tracking import MlflowClient
from omegaconf import DictConfig

from gfpas.report import claims, figures, tables
from gfpas.report.paper import paper_results
from gfpas.report.runs import Scope, search_runs
from gfpas.tracking.git import git_commit
from gfpas.tracking.run import tracked_run, tracking_uri

log = logging.getLogger(__name__)


def run(cfg: DictConfig) -> dict[str, str]:
    with tracked_run(cfg, run_name=f"report-{cfg.preset.name}-seed{cfg.seed}") as run_id:
        written = _write_report(cfg)
        if run_id is not None:
            mlflow.log_artifacts(str(Path(cfg.task.output_dir)), "report")
    return {"run_id": run_id, **written}


def _write_report(cfg: DictConfig) -> dict[str, str]:
    client = MlflowClient(tracking_uri(cfg))
    preset = cfg.preset.name
    scope = Scope(preset, cfg.seed)
    paper = paper_results(cfg.paths.paper_results)
    out = Path(cfg.task.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    built = [
        tables.table2(client, scope, paper),
        tables.search_table(client, scope),
        tables.table3(client, scope, paper),
        tables.table4(client, scope, paper),
        tables.table5(client, scope, paper),
    ]
    plots = figures.adaptation_figures(
        tables.four_case_runs(client, scope), out, client, cfg.task.reward_window
    )
    plots.append(
        figures.noise_ablation_figure(
            figures.noise_ablation_runs(client, scope),
            out / "fig3b_noise_ablation.png",
            client,
            f"Noise ablation: Laplace vs Gaussian (preset {preset}, seed {cfg.seed})",
        )
    )
    plots.append(
        figures.search_figure(search_runs(client, scope), out / "search_vs_random.png", client)
    )
    commit, dirty = git_commit()
    header = [
        f"# gfpas report — {scope}",
        "",
        f"Made by `python -m gfpas task=report preset={preset} seed={cfg.seed}` on "
        f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC from the MLflow store `{tracking_uri(cfg)}`, "
        f"code at commit `{commit[:10]}`{' (with local changes)' if dirty else ''}. Every "
        "figure below comes from a run in that store (run ids in the last column); the paper's "
        "figures (GTA V) are from `shared/reference/paper_results.yaml`, for reference only"
        + (
            "."
            if paper
            else f" (not found at `{cfg.paths.paper_results}`: those columns are empty)."
        ),
        "",
    ]
    body = [
        claims.markdown(claims.all_claims(client, scope), scope),
        *(t.markdown() for t in built),
    ]
    images = [f"![{p.stem}]({p.name})\n" for p in plots]
    (out / "report.md").write_text("\n".join([*header, *body, "## Plots", "", *images]))
    (out / "tables.tex").write_text("\n".join(t.latex() for t in built))
    log.info("wrote %s", out / "report.md")
    return {
        "report": str(out / "report.md"),
        "latex": str(out / "tables.tex"),
        **{p.stem: str(p) for p in plots},
    }
