"""MLflow tracking against a real sqlite store in tmp_path."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import mlflow
import numpy as np
import pytest
import yaml

from gfpas.es import Checkpointer
from gfpas.tasks import run_task
from gfpas.tasks.es_bench import state_dir
from gfpas.tracking.metrics import METRICS, STEP_AXES, log_metrics, markdown_table
from gfpas.tracking.params import config_hash, flatten
from gfpas.tracking.store import TASK_DESCRIPTIONS, absolute_tracking_uri
from tests.conftest import REPO


def all_runs(store, experiment="es_bench"):
    experiment_id = store.get_experiment_by_name(experiment).experiment_id
    return store.search_runs([experiment_id])


def test_single_run_logs_params_metrics_config_and_commit(make_cfg, store, tmp_path):
    cfg = make_cfg("preset=smoke", "optimizer=gaussian", "task.objective=rosenbrock")
    result = run_task(cfg)
    run = store.get_run(result["run_id"])
    assert run.info.status == "FINISHED"
    assert run.data.params["optimizer.noise"] == "gaussian"
    assert run.data.params["task.objective"] == "rosenbrock"
    assert run.data.params["preset.name"] == "smoke"
    assert run.data.tags["gfpas.noise"] == "gaussian"
    assert run.data.tags["gfpas.config_hash"] == config_hash(cfg)
    assert len(run.data.tags["mlflow.source.git.commit"]) == 40  # the gfpas checkout, not tmp_path
    history = store.get_metric_history(run.info.run_id, "es/mean_value")
    assert [m.step for m in history] == list(range(cfg.task.iterations))
    for name in ("es/best_value", "es/gradient_norm", "es/step_size", "es/wall_time_s"):
        assert len(store.get_metric_history(run.info.run_id, name)) == cfg.task.iterations
    assert run.data.metrics["es_bench/final_value"] == pytest.approx(result["es_bench/final_value"])
    config_path = mlflow.artifacts.download_artifacts(
        run_id=run.info.run_id, artifact_path="config.yaml", tracking_uri=store.tracking_uri
    )
    with open(config_path) as fh:
        logged = yaml.safe_load(fh)
    assert logged["optimizer"]["noise"] == "gaussian"
    assert logged["paths"]["root_dir"] == str(tmp_path)
    assert str(run.info.artifact_uri).startswith((tmp_path / "mlartifacts").as_uri())
    # The experiment opens on MLflow's runs table (not the GenAI landing page), described.
    experiment = store.get_experiment(run.info.experiment_id)
    assert experiment.tags["mlflow.experimentKind"] == "custom_model_development"
    assert experiment.tags["mlflow.note.content"] == TASK_DESCRIPTIONS["es_bench"]


def test_a_runs_identity_holds_the_preset_by_its_name_and_the_values_the_run_reads(make_cfg):
    smoke = config_hash(make_cfg("preset=smoke"))
    # task=es_bench reads the preset's es_* fields, not its adaptation design.
    assert config_hash(make_cfg("preset=smoke", "preset.adapt_population=64")) == smoke
    assert config_hash(make_cfg("preset=smoke", "preset.es_iterations=7")) != smoke
    assert config_hash(make_cfg("preset=smoke", "preset.name=renamed")) != smoke
    # A task that reads the field through an experiment's interpolation sees it changed.
    four_case = ["+experiment=four_case", "preset=smoke"]
    assert config_hash(make_cfg(*four_case, "preset.adapt_population=64")) != config_hash(
        make_cfg(*four_case)
    )


def test_a_study_describes_its_experiment_and_an_edit_in_the_ui_is_kept(make_cfg, store):
    described = "Paper Table 9: a study made up for this test."
    study = ["preset=smoke", "tracking.experiment=study"]
    run_task(make_cfg(*study, f"tracking.description='{described}'"))
    experiment = store.get_experiment_by_name("study")
    assert experiment.tags["mlflow.note.content"] == described
    assert experiment.tags["mlflow.experimentKind"] == "custom_model_development"
    # Without a description, a later run keeps the one the experiment has (say, typed in the UI).
    store.set_experiment_tag(experiment.experiment_id, "mlflow.note.content", "edited by hand")
    run_task(make_cfg(*study))
    assert store.get_experiment_by_name("study").tags["mlflow.note.content"] == "edited by hand"


def test_a_failing_run_ends_failed(make_cfg, store):
    # An SGD gain of 1e39 overflows float32 θ at the first update, which tell() refuses.
    cfg = make_cfg("preset=smoke", "optimizer.step=sgd", "optimizer.a=1e39")
    with pytest.raises(FloatingPointError, match="non-finite"):
        run_task(cfg)
    (run,) = all_runs(store)
    assert run.info.status == "FAILED"


def test_disabled_tracking_writes_no_store(make_cfg, tmp_path):
    result = run_task(make_cfg("preset=smoke", "tracking.enabled=false"))
    assert result["run_id"] is None
    assert not (tmp_path / "mlflow.db").exists()


def test_multirun_nests_jobs_under_a_parent(run_cli, store):
    run_cli(
        "preset=smoke",
        "-m",
        "optimizer=laplace,rademacher",
        "optimizer.estimator=es",
        "hydra/launcher=local",
    )
    assert_jobs_finished_under_one_parent(
        store, ["sphere-10-laplace-es", "sphere-10-rademacher-es"]
    )


def assert_jobs_finished_under_one_parent(store, job_names: list[str]) -> None:
    """One FINISHED sweep parent run, and a FINISHED child run under it per named job."""
    runs = all_runs(store)
    (parent,) = [r for r in runs if r.data.tags.get("gfpas.role") == "sweep"]
    children = [r for r in runs if r is not parent]
    assert parent.info.status == "FINISHED"
    assert sorted(r.info.run_name for r in children) == sorted(job_names)
    for child in children:
        assert child.data.tags["mlflow.parentRunId"] == parent.info.run_id
        assert child.info.status == "FINISHED"


def test_multirun_with_a_raising_job_marks_it_and_its_parent_failed(run_cli, store):
    result = run_cli(
        "preset=smoke",
        "optimizer.step=sgd",
        "-m",
        "optimizer.a=0.01,1e39",
        "hydra/launcher=local",
        check=False,
    )
    assert result.returncode != 0
    runs = all_runs(store)
    (parent,) = [r for r in runs if r.data.tags.get("gfpas.role") == "sweep"]
    statuses = sorted(
        (r.data.params["optimizer.a"], r.info.status) for r in runs if r is not parent
    )
    assert statuses == [("0.01", "FINISHED"), ("1e+39", "FAILED")]
    assert parent.info.status == "FAILED"
    assert not [r for r in runs if r.info.status == "RUNNING"]


def test_a_killed_run_resumes_to_the_same_iterate_and_closes_the_old_run(
    run_cli, store, tmp_path, make_cfg
):
    args = ["preset=quick", "task.objective=rosenbrock", "task.dim=20000", "task.iterations=600"]
    env = {**os.environ, "GFPAS_ROOT": str(tmp_path)}
    env.pop("MLFLOW_TRACKING_URI", None)
    checkpoints = Checkpointer(state_dir(make_cfg(*args)))
    process = subprocess.Popen(
        [sys.executable, "-m", "gfpas", *args, "task.checkpoint_every=5"],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 120
    while not checkpoints.path.exists() and time.time() < deadline:
        time.sleep(0.02)
    process.send_signal(signal.SIGKILL)
    process.wait()
    killed_at = checkpoints.load().iteration
    assert 0 < killed_at < 600

    run_cli(*args, "task.checkpoint_every=5")
    resumed = checkpoints.load()
    runs = all_runs(store)
    (first,) = [r for r in runs if "gfpas.resumed_from_run" not in r.data.tags]
    (second,) = [r for r in runs if r is not first]
    assert first.info.status == "KILLED"
    assert second.info.status == "FINISHED"
    assert second.data.tags["gfpas.resumed_from_run"] == first.info.run_id

    # The same config, uninterrupted, in another root.
    fresh_root = tmp_path / "fresh"
    fresh_env = {**env, "GFPAS_ROOT": str(fresh_root)}
    subprocess.run(
        [sys.executable, "-m", "gfpas", *args, "tracking.enabled=false"],
        cwd=tmp_path,
        env=fresh_env,
        check=True,
        capture_output=True,
    )
    fresh = Checkpointer(fresh_root / checkpoints.directory.relative_to(tmp_path)).load()
    assert resumed.iteration == fresh.iteration == 600
    assert np.array_equal(resumed.theta, fresh.theta)


def test_relative_uris_are_pinned_to_the_root(tmp_path):
    assert (
        absolute_tracking_uri("sqlite:///mlflow.db", tmp_path) == f"sqlite:///{tmp_path}/mlflow.db"
    )
    assert absolute_tracking_uri("sqlite:////abs/m.db", tmp_path) == "sqlite:////abs/m.db"
    assert absolute_tracking_uri("mlruns", tmp_path) == (tmp_path / "mlruns").as_uri()
    assert absolute_tracking_uri("http://127.0.0.1:5000", tmp_path) == "http://127.0.0.1:5000"


def test_flatten_uses_dotted_keys_and_bounds_length():
    flat = flatten({"a": {"b": 1, "c": [1, 2]}, "d": [{"e": "x"}], "long": "y" * 7000})
    assert flat == {"a.b": "1", "a.c": "[1, 2]", "d.0.e": "x", "long": "y" * 6000}


def test_unregistered_metric_names_are_refused():
    with pytest.raises(KeyError, match=r"not in gfpas\.tracking\.metrics\.METRICS"):
        log_metrics({"es/made_up": 1.0})
    # A <placeholder> entry stands for one segment of the name, and only its own metrics.
    log_metrics({"evaluate/by_road/rural/crash_free_pct": 90.0})
    log_metrics({"evaluate/by_condition/snow_day/off_road": 0.0})
    for name in (
        "evaluate/by_road/rural/made_up",
        "evaluate/by_road/a/b/crash_free_pct",
        "evaluate/by_road//episodes",
        "evaluate/by_road/rain-night/episodes",
        "evaluate/by_road/<road>/episodes",
    ):
        with pytest.raises(KeyError, match=name):
            log_metrics({name: 1.0})


def test_metrics_doc_is_generated_from_the_registry():
    assert (REPO / "docs" / "metrics.md").read_text() == markdown_table()
    # Every metric's namespace has its one step axis, documented.
    assert {name.split("/")[0] for name in METRICS} == set(STEP_AXES)
    assert "## Step axes" in markdown_table()


def test_a_step_shared_by_namespaces_with_different_axes_is_refused():
    with pytest.raises(ValueError, match="one axis per call"):
        log_metrics({"bc/train_total_mse": 1.0, "adapt/reward_pct": 2.0}, step=3)
    with pytest.raises(ValueError, match="one axis per call"):
        log_metrics({"evaluate/km": 1.0}, step=0)
    # es/ and adapt/ both count optimizer iterations: one call may carry both.
    log_metrics({"es/step_size": 0.1, "adapt/reward_pct": 2.0}, step=3)


@pytest.mark.slow  # two CLI runs of its own, for what the console shows
def test_output_is_quiet_by_default_and_verbose_shows_the_libraries(run_cli):
    args = ["task=bc", "model=tiny", "preset=smoke", "task.eval_episodes=0"]
    quiet = run_cli(*args)
    printed = quiet.stdout + quiet.stderr
    assert "bc tiny epochs 2/2" in printed  # gfpas' own progress line, one per epoch
    for chatter in ("GPU available", "litlogger", "it/s]", "Pickle", "Successfully registered"):
        assert chatter not in printed, chatter
    loud = run_cli(*args, "verbose=true")
    assert "GPU available" in loud.stdout + loud.stderr


def test_the_studys_own_report_does_not_mark_the_code_changed(tmp_path):
    from gfpas.tracking.git import OUTPUTS, git_commit

    def git(*args: str) -> None:
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / OUTPUTS).mkdir(parents=True)
    (tmp_path / OUTPUTS / "timings.md").write_text("before\n")
    (tmp_path / "code.py").write_text("x = 1\n")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "start")
    # The pipeline rewrites the tracked report as it runs: the code is as committed.
    (tmp_path / OUTPUTS / "timings.md").write_text("after\n")
    sha, dirty = git_commit(tmp_path / OUTPUTS)
    assert len(sha) == 40 and not dirty
    (tmp_path / "code.py").write_text("x = 2\n")
    assert git_commit(tmp_path / OUTPUTS) == (sha, True)
