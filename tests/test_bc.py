"""Behavioural cloning on tiny real demonstrations: loss falls, R1, resume after a kill."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from gfpas.models.cloning import r1
from gfpas.tasks import run_task

TINY = ["task=bc", "model=tiny", "preset=smoke", "task.eval_episodes=1"]


def test_r1_is_minus_the_best_validation_loss_of_the_last_five_epochs():
    assert r1([0.9, 0.1, 0.5, 0.4, 0.3, 0.35, 0.6]) == -0.3
    assert r1([0.2]) == -0.2
    assert r1([0.9, 0.8], window=1) == -0.8
    with pytest.raises(ValueError, match="at least one epoch"):
        r1([])


def test_training_lowers_the_loss_and_logs_everything(make_cfg, store, tmp_path):
    result = run_task(make_cfg(*TINY, "task.epochs=6"))
    run = store.get_run(result["run_id"])
    history = [m.value for m in store.get_metric_history(run.info.run_id, "bc/train_total_mse")]
    assert len(history) == 6 and history[-1] < history[0]
    for name in ("steering", "throttle", "brake", "total"):
        assert f"bc/test_{name}_mse" in run.data.metrics
        assert len(store.get_metric_history(run.info.run_id, f"bc/val_{name}_mse")) == 6
    assert run.data.metrics["bc/params"] == 11_499
    assert run.data.metrics["bc/r1"] == pytest.approx(
        -min(m.value for m in store.get_metric_history(run.info.run_id, "bc/val_total_mse")[-5:])
    )
    assert run.data.metrics["bc/eval_episodes"] == 1 and "bc/eval_reward_pct" in run.data.metrics
    assert run.data.tags["gfpas.model"] == "tiny"
    experiments = {e.name for e in store.search_experiments()}
    assert (
        "bc" in experiments
        and len(store.search_runs([store.get_experiment_by_name("bc").experiment_id])) == 1
    )
    # The demonstrations it needed were collected on the way, under its tag's name.
    assert (tmp_path / "data" / "demos" / run.data.tags["gfpas.dataset"] / "manifest.json").exists()
    assert Path(result["checkpoint"]).exists()


def test_checkpoints_load_with_weights_only(make_cfg):
    result = run_task(make_cfg(*TINY, "task.eval_episodes=0"))
    checkpoint = torch.load(result["checkpoint"], weights_only=True)
    assert checkpoint["epoch"] == 1 and "state_dict" in checkpoint  # index of the last epoch


def test_a_killed_training_resumes_from_its_last_checkpoint(tmp_path, run_cli, store):
    args = [*TINY, "task.epochs=200", "task.eval_episodes=0"]
    env = {**os.environ, "GFPAS_ROOT": str(tmp_path)}
    env.pop("MLFLOW_TRACKING_URI", None)
    command = [sys.executable, "-m", "gfpas", *args]
    process = subprocess.Popen(command, cwd=tmp_path, env=env, start_new_session=True,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.time() + 180
    while not list((tmp_path / "state" / "bc").glob("*/last.ckpt")) and time.time() < deadline:
        time.sleep(0.02)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    (last,) = (tmp_path / "state" / "bc").glob("*/last.ckpt")
    killed_at = torch.load(last, weights_only=True)["epoch"]
    assert killed_at < 200
    run_cli(*args)
    assert torch.load(last, weights_only=True)["epoch"] == 199
    runs = store.search_runs([store.get_experiment_by_name("bc").experiment_id])
    statuses = sorted(r.info.status for r in runs)
    assert statuses == ["FINISHED", "KILLED"]
    resumed = next(r for r in runs if r.info.status == "FINISHED")
    epochs = [m.step for m in store.get_metric_history(resumed.info.run_id, "bc/train_total_mse")]
    assert epochs and epochs[0] >= killed_at - 1 and epochs[-1] == 199
