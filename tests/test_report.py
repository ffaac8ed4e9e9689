"""The report from a tiny real run of the whole study (the smoke pipeline), and its parts."""

from __future__ import annotations

import os
import subprocess
import sys

import cv2
from mlflow.tracking import MlflowClient

from gfpas.report.table import Table, latex_escape

TITLES = (
    "Table 2",
    "Architecture search vs random search",
    "Table 3",
    "Table 4",
    "Table 5",
)
PLOTS = (
    "centre_reward_vs_iteration.png",
    "fig4_reward_per_episode.png",
    "crashes_vs_steps.png",
    "fig3b_noise_ablation.png",
    "search_vs_random.png",
)


def test_the_smoke_pipeline_reports_every_table_and_plot(tmp_path):
    env = {**os.environ, "GFPAS_ROOT": str(tmp_path)}
    env.pop("MLFLOW_TRACKING_URI", None)
    result = subprocess.run(
        [sys.executable, "-m", "gfpas.pipeline", "--preset", "smoke"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    # The table-4 setting "reward on T" of the large network is four-case (4): reused.
    assert "task=adapt: reused run" in result.stdout + result.stderr
    out = tmp_path / "docs" / "report" / "smoke"
    report = (out / "report.md").read_text()
    for title in TITLES:
        assert f"### {title}" in report
    assert "(no runs found)" not in report
    for case in (
        "(1) bojarski, w.o. demo",
        "(2) bojarski, w. demo",
        "(3) large, w.o. demo",
        "(4) large, w. demo",
    ):
        assert case in report
    assert "| random |" in report and "| es |" in report
    # Every claim of the paper is checked against a run of this store (none left unmeasured),
    # and Table 2 carries the closed-loop driving of each BC policy in both domains.
    claims = [line for line in report.splitlines() if line.startswith("- **")]
    assert len(claims) == 8 and all("*supported*" in c or "*not supported*" in c for c in claims), (
        claims
    )
    table2 = report.split("### Table 2")[1].split("###")[0]
    for model in ("bojarski", "small", "large"):
        row = next(line for line in table2.splitlines() if line.startswith(f"| {model} |"))
        assert row.split("|")[6].strip() == "2" and row.split("|")[9].strip() == "2", row
    for plot in PLOTS:
        image = cv2.imread(str(out / plot))
        assert image is not None and image.shape[0] > 100 and f"]({plot})" in report
    assert (out / "tables.tex").read_text().count(r"\begin{tabular}") == len(TITLES)
    # The searched architectures were exported as model configs.
    assert (tmp_path / "conf" / "model" / "searched_small_es.yaml").exists()

    # In the store, as the UI shows it: every experiment opens on its runs table, described;
    # the report is the artifacts of a report run; the study's policies are registered models.
    store = MlflowClient(f"sqlite:///{tmp_path}/mlflow.db")
    experiments = {e.name: e for e in store.search_experiments()}
    studies = {"collect", "bc", "evaluate", "four_case", "adapt_settings", "report"}
    assert studies <= set(experiments)
    for experiment in experiments.values():
        assert experiment.tags["mlflow.experimentKind"] == "custom_model_development"
        assert experiment.tags["mlflow.note.content"]
    assert experiments["four_case"].tags["mlflow.note.content"].startswith("Paper Table 3")
    (report_run,) = store.search_runs([experiments["report"].experiment_id])
    logged = {a.path for a in store.list_artifacts(report_run.info.run_id, "report")}
    assert {f"report/{name}" for name in ("report.md", "tables.tex", *PLOTS)} <= logged
    registered = {m.name for m in store.search_registered_models()}
    assert {"bojarski-bc", "small-bc", "large-bc", "large-adapted-T", "large-adapted-S+T"} <= (
        registered
    )


def test_a_finished_stage_is_reused_not_rerun(run_cli, store):
    args = ["task=es_bench", "preset=smoke", "reuse_finished=true"]
    run_cli(*args)
    second = run_cli(*args)
    assert "reused run" in second.stdout + second.stderr
    runs = store.search_runs([store.get_experiment_by_name("es_bench").experiment_id])
    assert len(runs) == 1
    # A different config is not the same stage.
    run_cli(*args, "seed=1")
    assert len(store.search_runs([store.get_experiment_by_name("es_bench").experiment_id])) == 2


def test_tables_write_markdown_and_latex():
    table = Table("T — 5 % & more", ["model", "loss"], [["large_net", "0.1"]], ["a note"])
    markdown = table.markdown()
    assert "| large_net | 0.1 |" in markdown and "> a note" in markdown
    latex = table.latex()
    assert r"large\_net & 0.1 \\" in latex and r"5 \% \& more" in latex
    assert latex_escape("a_b#c") == r"a\_b\#c"
    assert "(no runs found)" in Table("empty", ["a", "b"]).markdown()


def test_a_missing_paper_file_leaves_the_papers_columns_empty(tmp_path, caplog):
    from gfpas.report.paper import paper_results

    assert paper_results(tmp_path / "nowhere.yaml") == {}
    assert "paths.paper_results" in caplog.text
