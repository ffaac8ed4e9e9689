"""The report from a tiny real run of the whole study (the smoke pipeline), and its parts."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from itertools import accumulate
from pathlib import Path

import cv2
import pytest
from mlflow.entities import Run
from mlflow.tracking import MlflowClient

from gfpas.pipeline import stages
from gfpas.report import figures
from gfpas.report.runs import (
    Scope,
    finished_runs,
    metric_history,
    resume_chain,
    search_runs,
    settings_note,
)
from gfpas.report.table import Table, fmt, latex_escape
from gfpas.schema import preset_names
from gfpas.tasks import run_task
from gfpas.tracking.tags import RESUMED_FROM_RUN as RESUMED_FROM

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


# The README's main command at preset smoke: about 5 minutes here, most of `make test`'s
# budget, so `make test-slow` (and `make test-all`) run it.
@pytest.mark.slow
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
    # The comparison of search strategies: each over smoke's two seeds.
    search = report.split("### Architecture search vs random search")[1].split("###")[0]
    for strategy in ("es", "random", "evolution"):
        assert f"| paper | 252241 | {strategy} | 2 |" in search, search
    # Every claim of the paper is checked against a run of this store but Fig. 3b's, which
    # says why not: smoke's ablation runs are far too short for the noise to steer the
    # controller. Table 2 carries the closed-loop driving of each BC policy in both domains.
    claims = [line for line in report.splitlines() if line.startswith("- **")]
    assert len(claims) == 8, claims
    for claim in claims:
        if claim.startswith("- **Fig. 3b"):
            assert "*not measured*" in claim and "controller iteration" in claim, claim
        else:
            assert "*supported*" in claim or "*not supported*" in claim, claim
    table2 = report.split("### Table 2")[1].split("###")[0]
    for model in ("bojarski", "small", "large"):
        row = next(line for line in table2.splitlines() if line.startswith(f"| {model} |"))
        assert row.split("|")[6].strip() == "2" and row.split("|")[9].strip() == "2", row
    for plot in PLOTS:
        image = cv2.imread(str(out / plot))
        assert image is not None and image.shape[0] > 100 and f"]({plot})" in report
    assert (out / "tables.tex").read_text().count(r"\begin{tabular}") == len(TITLES)
    # The pipeline timed each stage into the report's directory (what the README points to).
    timings = (out / "timings.md").read_text()
    assert timings.count(" | done |") == len(stages()) and "Total:" in timings
    # The searched architectures were exported as model configs, and they are the small and
    # large networks of the tables (the paper's flow), as the report says.
    assert (tmp_path / "conf" / "model" / "searched_small_es.yaml").exists()
    for net in ("small", "large"):
        row = next(line for line in table2.splitlines() if line.startswith(f"| {net} |"))
        assert f"model=searched_{net}_es (exported by search run `" in row, row
    table3 = report.split("### Table 3")[1].split("###")[0]
    assert "large = model=searched_large_es (exported by search run `" in table3
    # Each case's centre gain, end minus start on its fixed episodes (smoke drives one, so it
    # has no standard error).
    lines3 = table3.splitlines()
    gain_column = (
        next(line for line in lines3 if line.startswith("| case |"))
        .split("|")
        .index(" centre gain (± s.e.) ")
    )
    gains = [line.split("|")[gain_column] for line in lines3 if line.startswith("| (")]
    assert len(gains) == 4 and all(re.fullmatch(r" [+-]\d+\.\d ", g) for g in gains), gains
    # Table 4 gives the distance driven beside the closed-loop reward, before and after
    # adaptation, for each of large's three reward settings.
    table4 = report.split("### Table 4")[1].split("###")[0].splitlines()
    header = next(line for line in table4 if line.startswith("| model |")).split("|")
    km_columns = [i for i, name in enumerate(header) if name.strip().endswith("target km")]
    row = next(line for line in table4 if line.startswith("| large |")).split("|")
    assert len(km_columns) == 4 and all(float(row[i]) >= 0 for i in km_columns), row

    # In the store, as the UI shows it: every experiment opens on its runs table, described;
    # the report is the artifacts of a report run; the study's policies are registered models.
    store = MlflowClient(f"sqlite:///{tmp_path}/mlflow.db")
    # (MLflow's own empty "Default" experiment is not gfpas'.)
    experiments = {e.name: e for e in store.search_experiments() if e.name != "Default"}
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
    assert {
        "bojarski-bc",
        "searched_small_es-bc",
        "searched_large_es-bc",
        "searched_large_es-adapted-T",
        "searched_large_es-adapted-S+T",
    } <= registered


def test_the_pipeline_compares_the_search_strategies_over_the_seeds_it_is_given(capsys):
    from gfpas.pipeline import main

    (comparison,) = [args for what, args in stages(search_seeds=3) if "over 3 seeds" in what]
    assert {"task.strategy=es,random,evolution", "seed=0,1,2", "task.export_name=null"} <= set(
        comparison
    )
    with pytest.raises(SystemExit) as exit_:
        main(["--preset", "smoke", "--search-seeds", "0"])
    assert exit_.value.code == 2
    assert "--search-seeds=0 is not allowed: give an integer >= 1" in capsys.readouterr().err


def test_the_pipeline_offers_every_shipped_preset(capsys):
    from gfpas.pipeline import main

    with pytest.raises(SystemExit) as exit_:
        main(["--preset", "nonesuch"])
    assert exit_.value.code == 2
    error = capsys.readouterr().err
    shipped = preset_names()
    assert "standard" in shipped
    assert f"invalid choice: 'nonesuch' (choose from {', '.join(map(repr, shipped))})" in error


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


# The cheapest run whose history the report reads (the search table's "best after N" and the
# search-vs-random plot): a random search of six child trainings.
SEARCH = ["task=search", "preset=smoke", "search_space=tiny", "task.strategy=random",
          "task.child_trainings=6"]  # fmt: skip
# Runs it, SIGKILLed inside its fourth child training: three trainings are recorded.
SEARCH_KILLER = """
import os, signal, sys
import lightning

fit = lightning.Trainer.fit
fits = []

def fit_then_die(self, *args, **kwargs):
    fits.append(1)
    if len(fits) == 4:
        os.kill(os.getpid(), signal.SIGKILL)
    return fit(self, *args, **kwargs)

lightning.Trainer.fit = fit_then_die
from gfpas.app import main
sys.argv[1:] = {args!r}
main()
"""


def test_a_history_is_merged_over_the_resume_chain_back_to_a_fresh_start(store):
    experiment = store.create_experiment("chain")

    def make_run(values: dict[int, float], after: str | None, resume: bool, status: str) -> Run:
        tags = {RESUMED_FROM: after} if after else {}
        run_id = store.create_run(experiment, tags=tags).info.run_id
        store.log_param(run_id, "resume", str(resume))  # as a run logs its config
        for step, value in values.items():
            store.log_metric(run_id, "m", value, step=step)
        store.set_terminated(run_id, status)
        return store.get_run(run_id)

    before = make_run({0: 9.0, 3: 9.0}, None, True, "FINISHED")
    fresh = make_run({0: 1.0, 1: 2.0}, before.info.run_id, False, "KILLED")  # resume=false
    resumed = make_run({1: 3.0, 2: 4.0}, fresh.info.run_id, True, "FAILED")  # re-logs step 1
    rerun = make_run({}, resumed.info.run_id, True, "FINISHED")
    assert [r.info.run_id for r in resume_chain(store, rerun)] == [
        r.info.run_id for r in (fresh, resumed, rerun)
    ]
    assert metric_history(store, rerun, "m") == ([0, 1, 2], [1.0, 3.0, 4.0])
    # A predecessor the store does not hold ends the chain.
    orphan = make_run({5: 1.0}, "0" * 32, True, "FINISHED")
    assert metric_history(store, orphan, "m") == ([5], [1.0])


def logged(store: MlflowClient, run_id: str, key: str) -> dict[int, float]:
    history = sorted(store.get_metric_history(run_id, key), key=lambda m: (m.step, m.timestamp))
    return {m.step: m.value for m in history}


def test_the_report_reads_a_resumed_runs_whole_history(
    tmp_path, run_cli, store, make_cfg, monkeypatch
):
    env = {**os.environ, "GFPAS_ROOT": str(tmp_path)}
    env.pop("MLFLOW_TRACKING_URI", None)
    script = SEARCH_KILLER.format(args=SEARCH)
    killed = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env,
                            capture_output=True, text=True, timeout=300)  # fmt: skip
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-3000:]
    run_cli(*SEARCH)  # resumes the killed run's state
    run_cli(*SEARCH)  # restarted over the finished state: it trains and logs no step
    experiment = store.get_experiment_by_name("search").experiment_id
    runs = store.search_runs([experiment], order_by=["attributes.start_time ASC"])
    first, resumed, restarted = runs
    assert [r.info.status for r in runs] == ["KILLED", "FINISHED", "FINISHED"]
    assert resumed.data.tags[RESUMED_FROM] == first.info.run_id
    assert restarted.data.tags[RESUMED_FROM] == resumed.info.run_id
    key = "search/training_best_reward"
    parts = [logged(store, r.info.run_id, key) for r in runs]
    # The history is split: no run holds all of it, the newest none of it.
    assert (list(parts[0]), list(parts[1]), parts[2]) == ([1, 2, 3], [4, 5, 6], {})
    whole = {step: value for part in parts for step, value in part.items()}

    plotted = {}
    line_plot = figures.line_plot

    def recording_plot(panels, xlabel, path, title=""):
        plotted[path.name] = dict(panels)
        return line_plot(panels, xlabel, path, title)

    monkeypatch.setattr(figures, "line_plot", recording_plot)
    report = Path(run_task(make_cfg("task=report", "preset=smoke"))["report"]).read_text()
    budget = restarted.data.params["reward.param_budget"]
    series = plotted["search_vs_random.png"][f"best reward so far (tiny, budget {budget})"]
    assert {label: (list(x), list(y)) for label, (x, y) in series.items()} == {
        "random": (sorted(whole), [whole[s] for s in sorted(whole)])
    }
    # The table's row: the newest run's final figures, and "best after N" from the history
    # its chain holds (N = its trainings, the only strategy of its pair here).
    m = restarted.data.metrics
    assert {k: m[k] for k in m if k.startswith("search/final_")} == {
        k: v for k, v in resumed.data.metrics.items() if k.startswith("search/final_")
    }
    trainings = int(m["search/final_child_trainings"])
    assert trainings == 6 and whole[trainings] == m["search/final_best_reward"]
    table = report.split("### Architecture search vs random search")[1].split("###")[0]
    (row,) = [line for line in table.splitlines() if line.startswith("| tiny |")]
    assert [cell.strip() for cell in row.strip("|").split("|")] == [
        "tiny",
        budget,
        "random",
        "1",
        fmt(m["search/final_best_reward"], ".5f"),
        fmt(whole[trainings], ".5f"),
        str(trainings),
        # Smoke trains every child 1 epoch.
        str(trainings),
        fmt(m["search/final_best_r1"], ".5f"),
        fmt(m["search/final_best_params"], ",.0f"),
        f"`{restarted.data.tags['gfpas.search.best_arch']}`",
        f"`{restarted.info.run_id[:8]}`",
    ]


def test_table_2_reads_the_train_loss_of_a_bc_run_that_resumed_a_finished_training(make_cfg, store):
    from gfpas.report.tables import table2

    args = ("task=bc", "model=tiny", "preset=smoke", "task.eval_episodes=0")
    run_task(make_cfg(*args))
    run_task(make_cfg(*args))  # resumes the finished checkpoint: trains and logs no epoch
    experiment = store.get_experiment_by_name("bc").experiment_id
    first, resumed = store.search_runs([experiment], order_by=["attributes.start_time ASC"])
    assert not store.get_metric_history(resumed.info.run_id, "bc/train_total_mse")
    trained = store.get_metric_history(first.info.run_id, "bc/train_total_mse")
    last = max(trained, key=lambda m: (m.step, m.timestamp)).value
    (row,) = table2(store, Scope("smoke"), {}).rows
    assert row[0] == "tiny" and row[2] == fmt(last) and row[-1] == f"`{resumed.info.run_id[:8]}`"


def test_a_report_of_one_seed_reads_only_that_seeds_runs(store):
    from gfpas.tracking import tags

    experiment = store.create_experiment("bc")
    by_seed = {}
    for seed in (0, 1, 0):  # seed 0 twice: both are its
        run_id = store.create_run(
            experiment, tags={tags.TASK: "bc", tags.PRESET: "smoke"}
        ).info.run_id
        store.log_param(run_id, "seed", str(seed))  # as a run logs its config
        store.set_terminated(run_id, "FINISHED")
        by_seed.setdefault(seed, []).append(run_id)

    def found(scope: Scope) -> list[str]:
        return [r.info.run_id for r in finished_runs(store, "bc", scope)]

    assert found(Scope("smoke", seed=0)) == by_seed[0][::-1]  # newest first
    assert found(Scope("smoke", seed=1)) == by_seed[1]
    assert sorted(found(Scope("smoke"))) == sorted(by_seed[0] + by_seed[1])
    assert found(Scope("quick", seed=0)) == []
    assert str(Scope("smoke", seed=1)) == "preset `smoke`, seed 1"


def test_runs_of_a_stand_in_changed_since_its_bc_run_stay_out_of_the_tables(store):
    from gfpas.report.tables import bc_evaluations, four_case_runs
    from gfpas.tracking import tags

    experiment = store.create_experiment("study")

    def finished(task: str, dropout_keep: str, **run_tags: str) -> str:
        run_id = store.create_run(
            experiment, tags={tags.TASK: task, tags.PRESET: "smoke", tags.MODEL: "large",
                              **run_tags},
        ).info.run_id  # fmt: skip
        store.log_param(run_id, "model.conv.1.dropout_keep", dropout_keep)
        store.set_terminated(run_id, "FINISHED")
        return run_id

    four_case = {tags.REWARD_ON: "T"}
    finished("bc", "1.0")
    finished("adapt", "1.0", **four_case, **{tags.INIT: "random"})
    finished("adapt", "1.0", **four_case, **{tags.INIT: "demo"})
    finished("evaluate", "1.0", **{tags.POLICY_SOURCE: "bc", tags.DOMAIN: "target"})
    # The stand-in changes (dropout after its second convolution) and is trained again; a
    # param only the new runs log (one added to the schema since) does not tell them apart.
    retrained = finished("bc", "0.7")
    store.log_param(retrained, "model.searched_by", "None")
    adapted = finished("adapt", "0.7", **four_case, **{tags.INIT: "demo"})
    deeper = finished("adapt", "0.7", **four_case, **{tags.INIT: "random"})
    store.log_param(deeper, "model.conv.2.dropout_keep", "1.0")  # a layer the BC run has not
    scope = Scope("smoke")
    assert {k: r.info.run_id for k, r in four_case_runs(store, scope).items()} == {
        ("large", "demo"): adapted  # the old network's random case, nor the deeper one's
    }
    assert bc_evaluations(store, scope) == {}  # the new network is not driven yet
    # With the old network's BC run the newest, its runs are the tables' again.
    finished("bc", "1.0")
    assert {k[1] for k in four_case_runs(store, scope)} == {"random", "demo"}


def test_a_claim_of_both_models_is_not_supported_by_one(store):
    from gfpas.report.claims import demo_crashes_less
    from gfpas.report.tables import four_case_runs
    from gfpas.tracking import tags

    experiment = store.create_experiment("four_case")

    def case(model: str, init: str, crashes: int, episode_s: str = "20.0") -> str:
        run_id = store.create_run(
            experiment, tags={tags.TASK: "adapt", tags.PRESET: "smoke", tags.MODEL: model,
                              tags.INIT: init, tags.REWARD_ON: "T"},
        ).info.run_id  # fmt: skip
        store.log_param(run_id, "task.episode_s", episode_s)
        store.log_metric(run_id, "adapt/total_crashes", crashes)
        store.log_metric(run_id, "adapt/total_episodes", 100)
        store.set_terminated(run_id, "FINISHED")
        return run_id

    case("bojarski", "random", 90)
    case("bojarski", "demo", 20)
    case("large", "demo", 25)  # large's random case is not run
    claim = demo_crashes_less(store, Scope("smoke"))
    assert claim.verdict == "not measured for large"
    assert "bojarski: 0.200 crashes/episode with demonstrations, 0.900 without" in claim.evidence
    assert "large: no finished run of each case" in claim.evidence
    case("large", "random", 50)  # 0.25 / 0.5: a ratio of 0.5 fails the bar of a third
    assert demo_crashes_less(store, Scope("smoke")).verdict == "not supported"
    # A newer random case on longer episodes is not compared with the demonstration's.
    longer = case("large", "random", 99, episode_s="40.0")
    assert four_case_runs(store, Scope("smoke"))[("large", "random")].info.run_id != longer
    assert demo_crashes_less(store, Scope("smoke")).verdict == "not supported"
    longer_demo = case("large", "demo", 30, episode_s="40.0")  # 0.30 / 0.99: now alike
    chosen = four_case_runs(store, Scope("smoke"))
    assert {k: r.info.run_id for k, r in chosen.items() if k[0] == "large"} == {
        ("large", "random"): longer, ("large", "demo"): longer_demo
    }  # fmt: skip
    assert demo_crashes_less(store, Scope("smoke")).verdict == "supported"


def test_the_adaptation_claim_gives_the_centres_gain_with_its_standard_error(store):
    from gfpas.report.claims import demo_adapts
    from gfpas.report.tables import table3
    from gfpas.tracking import tags

    experiment = store.create_experiment("four_case")

    def case(model: str, metrics: dict[str, float]) -> None:
        run_id = store.create_run(
            experiment, tags={tags.TASK: "adapt", tags.PRESET: "smoke", tags.MODEL: model,
                              tags.INIT: "demo", tags.REWARD_ON: "T"},
        ).info.run_id  # fmt: skip
        store.log_param(run_id, "task.episode_s", "20.0")
        for key, value in metrics.items():
            store.log_metric(run_id, key, value)
        store.set_terminated(run_id, "FINISHED")

    start_end = {"adapt/initial_centre_reward_pct": 80.0, "adapt/final_centre_reward_pct": 92.0}
    converged = {"adapt/converged": 1.0, "adapt/centre_iterations": 6}
    case("bojarski", start_end | converged | {
        "adapt/centre_reward_gain_pct": 12.0, "adapt/centre_reward_gain_se_pct": 4.5,
        "adapt/centre_episodes_better": 9, "adapt/centre_episodes_worse": 2,
    })  # fmt: skip
    case("large", start_end | converged)  # a run from before the paired gain was logged
    claim = demo_adapts(store, Scope("smoke"))
    assert claim.verdict == "supported"  # the bar is the gain; its error is the reader's
    assert (
        "bojarski: centre target reward 80.0 → 92.0 % (+12.0 ± 4.5 points, 9 episodes better "
        "/ 2 worse), converged after 5 iterations" in claim.evidence
    )
    assert "large: centre target reward 80.0 → 92.0 % (+12.0 points), converged" in claim.evidence
    # Table 3 gives the same gain per case, under the paper's case numbers (the random cases
    # are not in this store).
    table = table3(store, Scope("smoke"), {})
    column = table.columns.index("centre gain (± s.e.)")
    assert [row[column] for row in table.rows] == ["+12.0 ± 4.5", "+12.0"]
    assert [row[0] for row in table.rows] == ["(2) bojarski, w. demo", "(4) large, w. demo"]


def test_tables_4_5_claims_need_large_in_every_reward_setting(store):
    from gfpas.report.claims import adapted_brakes
    from gfpas.tracking import tags

    experiment = store.create_experiment("adapt_settings")
    for setting, brake in (("S", 0.6), ("T", None)):  # T ran but measured no brake; no S+T
        run_id = store.create_run(
            experiment, tags={tags.TASK: "adapt", tags.PRESET: "smoke", tags.MODEL: "large",
                              tags.INIT: "demo", tags.REWARD_ON: setting},
        ).info.run_id  # fmt: skip
        if brake is not None:
            store.log_metric(run_id, "adapt/initial_scene_brake", 0.2)
            store.log_metric(run_id, "adapt/final_scene_brake", brake)
        store.set_terminated(run_id, "FINISHED")
    claim = adapted_brakes(store, Scope("smoke"))
    assert claim.verdict == "not measured for large S+T, large T"
    assert claim.evidence == (
        "large S: brake 0.200 → 0.600; large S+T: no finished run; large T: no finished run"
    )


def test_the_noise_claim_compares_laplace_and_gaussian_setting_by_setting(store):
    from gfpas.report.claims import laplace_less_noisy
    from gfpas.tracking import tags

    experiment = store.create_experiment("noise_ablation")
    assert laplace_less_noisy(store, Scope("smoke")).verdict == "not measured"

    def search(
        noise: str, scale: str, best: float, iterations: int = 10, killed_after: int = 0
    ) -> None:
        """A finished run of `iterations` controller iterations; `killed_after` > 0: a run
        killed after that many of them and a second that resumed it and did the rest."""
        run_tags = {tags.TASK: "search", tags.PRESET: "smoke", tags.NOISE: noise,
                    tags.STUDY: tags.NOISE_ABLATION_STUDY, tags.ESTIMATOR: "es",
                    tags.NOISE_SCALE: scale}  # fmt: skip
        first = 0
        if killed_after:
            killed = store.create_run(experiment, tags=run_tags).info.run_id
            for step in range(killed_after):
                store.log_metric(killed, "search_iteration/reward", best, step=step)
            store.set_terminated(killed, "KILLED")
            run_tags = {**run_tags, tags.RESUMED_FROM_RUN: killed}
            first = killed_after
        run_id = store.create_run(experiment, tags=run_tags).info.run_id
        for step in range(first, iterations):
            store.log_metric(run_id, "search_iteration/reward", best, step=step)
        store.log_metric(run_id, "search/final_best_reward", best)
        store.set_terminated(run_id, "FINISHED")

    # Runs of one controller iteration: the best child is the first population's luck.
    search("laplace", "0.05", -0.01, iterations=1)
    search("gaussian", "0.05", -0.20, iterations=1)
    claim = laplace_less_noisy(store, Scope("smoke"))
    assert claim.verdict == "not measured"
    assert claim.evidence.startswith("the ablation's runs made at most 1 controller iteration (")

    # Laplace's mean is higher, carried by one setting; Gaussian is higher in the other two.
    for scale, laplace, gaussian in (("0.05", -0.01, -0.20), ("0.1", -0.10, -0.09),
                                     ("0.2", -0.10, -0.08)):  # fmt: skip
        search("laplace", scale, laplace)
        search("gaussian", scale, gaussian)
    claim = laplace_less_noisy(store, Scope("smoke"))
    assert claim.verdict == "not supported"
    assert "es scale 0.05: -0.0100 vs -0.2000" in claim.evidence
    assert "laplace higher in 1 of 3, mean -0.0700 vs -0.1233" in claim.evidence
    search("laplace", "0.1", -0.05)  # the newest run of a setting counts: now 2 of 3
    assert laplace_less_noisy(store, Scope("smoke")).verdict == "supported"

    # A run resumed after 8 of its 10 iterations counts all 10, not the 2 it logged itself.
    search("laplace", "0.4", -0.30, killed_after=8)
    search("gaussian", "0.4", -0.01)
    claim = laplace_less_noisy(store, Scope("smoke"))
    assert "es scale 0.4: -0.3000 vs -0.0100" in claim.evidence
    assert "laplace higher in 2 of 4" in claim.evidence


def test_the_tables_say_how_each_adaptation_searched(store):
    experiment = store.create_experiment("four_case")

    def adapted(**params: str) -> Run:
        run_id = store.create_run(experiment).info.run_id
        for key, value in params.items():
            store.log_param(run_id, key.replace("__", "."), value)
        return store.get_run(run_id)

    default = {
        "optimizer__population": "4",
        "optimizer__a": "0.04",
        "optimizer__scale": "0.1",
        "task__last_layers": "None",
        "task__action_change_pct": "None",
        "task__episode_s": "20.0",
    }
    head = {
        **default,
        "task__episode_s": "40.0",
        "task__last_layers": "1",
        "optimizer__population": "16",
        "task__action_change_pct": "3.4",
    }
    note = settings_note([("(1)", adapted(**default)), ("(2)", adapted(**head)),
                          ("(3)", adapted(**default))])  # fmt: skip
    first, second = note.removeprefix("Adapted with: ").split("; ")
    assert first.startswith("(1), (3): `task.iterations=null task.episode_s=20.0")
    assert "task.last_layers=null " in first and "task.episode_s=40.0 " in second
    assert "optimizer.population=4 " in first and "optimizer.scale=0.1 " in first
    assert first.endswith("task.action_change_pct=null`")
    # A calibrated noise scale: optimizer.scale was not used, so the note leaves it out.
    assert "task.last_layers=1 " in second and "optimizer.population=16 " in second
    assert "optimizer.scale" not in second and second.endswith("task.action_change_pct=3.4`.")


def test_the_search_comparison_averages_each_strategy_over_its_seeds(store, monkeypatch):
    from gfpas.report.tables import _ahead_of_others, search_table
    from gfpas.tracking import tags

    experiment = store.create_experiment("search_small")

    def search(
        strategy: str, seed: int, best: list[float], epochs: list[int], halving: str = ""
    ) -> None:
        """A finished search run as task=search logs one: its best reward and its children's
        epochs so far after each training (`epochs`: each child's), its final figures and its
        trainings; `halving`: its successive-halving screen's tag."""
        run = store.create_run(
            experiment,
            tags={
                tags.TASK: "search",
                tags.PRESET: "smoke",
                tags.SEARCH_STRATEGY: strategy,
                tags.SEARCH_SPACE: "paper",
                **({tags.SEARCH_HALVING: halving} if halving else {}),
            },
        )
        run_id = run.info.run_id
        store.log_param(run_id, "reward.param_budget", "252241")
        store.log_param(run_id, "seed", str(seed))
        for step, (value, spent) in enumerate(zip(best, accumulate(epochs), strict=True), 1):
            store.log_metric(run_id, "search/training_best_reward", value, step=step)
            store.log_metric(run_id, "search/training_child_epochs", spent, step=step)
        final = {"best_reward": best[-1], "best_r1": best[-1], "best_params": 1000 + seed,
                 "child_trainings": len(best), "child_epochs": sum(epochs)}  # fmt: skip
        for key, value in final.items():
            store.log_metric(run_id, f"search/final_{key}", value)
        trainings = [{"arch": f"{strategy}-{seed}", "reward": best[-1], "status": "trained"}]
        store.log_text(run_id, json.dumps(trainings), "search/trainings.json")
        store.set_terminated(run_id, "FINISHED")

    # The ES's deeper children train more epochs.
    search("es", 0, [-5.0, -3.0, -2.0, -2.0], [2, 2, 4, 4])
    search("es", 1, [-6.0, -4.0, -4.0, -1.0], [2, 4, 4, 4])
    search("random", 0, [-5.0, -4.0, -4.0], [2, 2, 2])
    search("random", 1, [-3.0, -3.0, -3.0], [2, 2, 2])
    # The newest run of seed 1: it stands for it.
    search("random", 1, [-9.0, -9.0, -9.0], [3, 3, 3])
    # Random search with a screen: more children, most of them trained 1 epoch.
    screen = "1 epochs, keep 0.25"
    search("random", 0, [-6.0, -4.0, -3.0, -3.0, -2.0, -2.0], [3, 1, 1, 3, 1, 1], screen)
    search("random", 1, [-5.0, -5.0, -2.0, -2.0, -2.0, -2.0], [3, 1, 1, 1, 1, 1], screen)
    # A report of seed 0 still compares the strategies over every seed.
    (es, random, screened) = search_table(store, Scope("smoke", seed=0)).rows
    assert screened[2:4] == ["random + halving (1 epochs, keep 0.25)", "2"]
    # After N = 3 trainings (random's): es -2 and -4, random -4 and -9.
    assert es[:8] == ["paper", "252241", "es", "2", "-1.50000 ± 0.70711", "-3.00000 ± 1.41421",
                      "4", "13 ± 1"]  # fmt: skip
    assert random[:8] == ["paper", "252241", "random", "2", "-6.50000 ± 3.53553",
                          "-6.50000 ± 3.53553", "3", "8 ± 2"]  # fmt: skip
    # The best seed's child: es seed 1 (-1).
    assert es[8:11] == ["-1.00000", "1,001", "`es-1`"] and len(es[11].split()) == 2
    (after_n, screened_after_n, within_epochs, screened_within) = search_table(
        store, Scope("smoke", seed=0)
    ).notes[1:]
    assert (
        "after N = 3 trainings: es is ahead of random by 3.50000 on the means (ahead on 2 of 2 "
        "seeds, level on 0)" in after_n
    )
    # A screened strategy is compared with the same strategy without a screen, not with es.
    # After 3 children: -3 and -2 against -4 and -9; within 6 child-epochs the same (seed 0:
    # its first 3 children; seed 1: its first 4).
    for note in (screened_after_n, screened_within):
        assert (
            "random + halving (1 epochs, keep 0.25) is ahead of random by 4.00000 on the means "
            "(ahead on 2 of 2 seeds, level on 0)" in note
        )
    # Within E = 6 child-epochs (random seed 0's): es -3 (2 children) and -4 (2), random -4
    # (3) and -9 (2).
    assert (
        "within E = 6 child-epochs (the fewest any run used): es is ahead of random by 3.00000 "
        "on the means (ahead on 2 of 2 seeds, level on 0)" in within_epochs
    )
    # Where the means are equal (a screen that promoted the same best children), it says so.
    level = _ahead_of_others(
        "paper", "1", "after N", {"random": {0: -1.0}, "r + h": {0: -1.0}}, "r + h", ["random"]
    )
    assert level.endswith(
        "r + h is level with random on the means (ahead on 0 of 1 seeds, level on 1)."
    )

    plotted = {}
    monkeypatch.setattr(figures, "line_plot", lambda panels, *_: plotted.update(dict(panels)))
    figures.search_figure(search_runs(store, Scope("smoke")), Path("unused.png"), store)
    lines = plotted["best reward so far (paper, budget 252241)"]
    x, mean, sd = lines["es, mean ± sd of 2 seeds"]
    assert (x, mean) == ([1, 2, 3, 4], [-5.5, -3.5, -3.0, -1.5])
    assert sd == pytest.approx([0.70711, 0.70711, 1.41421, 0.70711], abs=1e-5)
    x, mean, _ = lines["random, mean ± sd of 2 seeds"]
    assert (x, mean) == ([1, 2, 3], [-7.0, -6.5, -6.5])
