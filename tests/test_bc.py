"""Behavioural cloning on tiny real demonstrations: loss falls, R1, resume after a kill."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import mlflow
import mlflow.models
import numpy as np
import pytest
import torch

from gfpas import trained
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
    # ... and are the run's MLflow dataset inputs, one per split, digest = the dataset hash.
    dataset_hash = run.data.tags["gfpas.dataset"]
    inputs = {
        next(t.value for t in i.tags if t.key == "mlflow.data.context"): i.dataset
        for i in run.inputs.dataset_inputs
    }
    assert sorted(inputs) == ["test", "train", "val"]
    for split, dataset in inputs.items():
        assert dataset.name == f"demos-{dataset_hash}-{split}" and dataset.digest == dataset_hash
        assert json.loads(dataset.source)["uri"] == str(tmp_path / "data" / "demos" / dataset_hash)
    # The trained policy is the run's MLflow model, with the frame-to-controls signature.
    mlflow.set_tracking_uri(store.tracking_uri)
    model_info = mlflow.models.get_model_info(f"runs:/{run.info.run_id}/policy")
    (frames,) = model_info.signature.inputs.inputs
    assert frames.type == np.dtype(np.uint8) and frames.shape == (-1, 66, 200, 3)
    assert [c["name"] for c in model_info.signature.outputs.to_dict()] == [
        "steering",
        "throttle",
        "brake",
    ]


def test_checkpoints_load_with_weights_only(make_cfg):
    result = run_task(make_cfg(*TINY, "task.eval_episodes=0"))
    checkpoint = torch.load(result["checkpoint"], weights_only=True)
    assert checkpoint["epoch"] == 1 and "state_dict" in checkpoint  # index of the last epoch


# In make test-slow: test_faults.py resumes a training killed mid-epoch to the same weights,
# and test_tracking.py closes a killed run as KILLED; this one does both through the CLI.
@pytest.mark.slow
def test_a_killed_training_resumes_from_its_last_checkpoint(tmp_path, run_cli, store):
    # Enough epochs that the kill at the first checkpoint lands well before the end.
    args = [*TINY, "task.epochs=40", "task.eval_episodes=0"]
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
    assert killed_at < 40
    run_cli(*args)
    assert torch.load(last, weights_only=True)["epoch"] == 39
    runs = store.search_runs([store.get_experiment_by_name("bc").experiment_id])
    statuses = sorted(r.info.status for r in runs)
    assert statuses == ["FINISHED", "KILLED"]
    resumed = next(r for r in runs if r.info.status == "FINISHED")
    epochs = [m.step for m in store.get_metric_history(resumed.info.run_id, "bc/train_total_mse")]
    assert epochs and epochs[0] >= killed_at - 1 and epochs[-1] == 39


def test_relabelled_frames_carry_the_experts_action_for_the_policys_states(tmp_path):
    import numpy as np

    from gfpas.driving.env import DriveEnv, as_domain
    from gfpas.models.dagger import relabelled_shard

    def weave(observation, env):  # a policy that is not the expert: it weaves, slowly
        return np.array([0.08 * np.sin(env._steps / 3), 0.2, 0.0], dtype=np.float32)

    domain = {"roads": ["highway"], "episode_s": 3.0}
    record = relabelled_shard(weave, domain, [11], tmp_path / "round-01")
    labels = np.load(tmp_path / "round-01" / "labels.npy")
    env = DriveEnv(as_domain(domain))
    env.reset(seed=11)
    expected, executed = [], []
    for _ in range(record["frames"]):
        expected.append(env.expert_action())
        executed.append(weave(None, env))
        env.step(executed[-1])
    assert record["frames"] == len(labels) > 5
    # Every frame is labelled with the expert's action in the state the policy reached...
    assert np.array_equal(labels, np.array(expected))
    # ...and the policy, not the expert, drove there.
    assert not np.allclose(np.array(executed), labels, atol=0.05)


def test_a_dagger_round_trains_on_the_demonstrations_plus_the_relabelled_frames(make_cfg, store):
    from gfpas import schema
    from gfpas.demonstrations import dataset_dir
    from gfpas.driving.dataset import DemoSplit, read_shard_record

    dagger = ["task.dagger.rounds=1", "task.dagger.episodes=1", "task.dagger.epochs=1"]
    cfg = make_cfg(*TINY, "task.epochs=2", *dagger)
    result = run_task(cfg)
    shard = trained.state_dir_of(cfg) / "dagger" / "round-01"
    record = read_shard_record(shard)
    assert record is not None and record["frames"] > 0
    # 2 epochs on the demonstrations, then 1 more on demonstrations + relabelled frames.
    history = store.get_metric_history(result["run_id"], "bc/train_total_mse")
    assert len(history) == 3
    root = dataset_dir(cfg.task.data, cfg.seed, cfg.paths.data_dir)
    joined = DemoSplit(root, "train", (shard,))
    assert len(joined) == len(DemoSplit(root, "train")) + record["frames"]
    # DAgger is part of the training's identity: its checkpoints are not a plain BC's.
    assert trained.state_dir_of(cfg) != trained.state_dir_of(make_cfg(*TINY, "task.epochs=2"))
    with pytest.raises(ValueError, match=r"task\.dagger\.episodes=0"):
        schema.validate(make_cfg(*TINY, "task.dagger.rounds=1", "task.dagger.episodes=0"))


def test_a_cosine_schedule_decays_the_rate_to_zero_over_all_epochs_and_resumes(make_cfg, store):
    from gfpas.models.cloning import load_policy_checkpoint

    cfg = make_cfg(*TINY, "task.epochs=2", "task.lr_schedule=cosine", "task.balance.share=0.3")
    result = run_task(cfg)
    checkpoint = torch.load(trained.state_dir_of(cfg) / "last.ckpt", weights_only=True)
    (schedule,) = checkpoint["lr_schedulers"]
    assert schedule["T_max"] == 2 and schedule["last_epoch"] == 2
    # After the last epoch's step the rate is cos(pi)'s: zero.
    assert checkpoint["optimizer_states"][0]["param_groups"][0]["lr"] == pytest.approx(0.0)
    assert load_policy_checkpoint(Path(result["checkpoint"]), "retrain").hparams.cosine_epochs == 2
    # Schedule and balance are part of the training's identity.
    constant = make_cfg(
        *TINY, "task.epochs=2", "task.lr_schedule=constant", "task.balance.share=0.3"
    )
    assert trained.state_dir_of(cfg) != trained.state_dir_of(constant)


def test_augmentation_redraws_the_scene_within_its_ranges_and_leaves_the_gauge():
    from gfpas.models.augment import AugmentConfig, augment_frames

    frames = torch.full((64, 3, 66, 200), 100.0)
    frames[:, :, -3:, :50] = 255.0  # the lit gauge
    torch.manual_seed(0)
    ranges = {"gain": 0.35, "contrast": 0.0, "tint": 0.0, "noise": 0.0}
    out = augment_frames(frames, ranges, keep_bottom_rows=3)
    assert torch.equal(out[:, :, -3:], frames[:, :, -3:])
    # A flat frame under gain alone: one brightness per frame, within exp(±0.35) of 100.
    scene = out[:, :, :-3]
    per_frame = scene.amax(dim=(1, 2, 3))
    assert torch.equal(per_frame, scene.amin(dim=(1, 2, 3)))
    assert per_frame.min() >= 100 * np.exp(-0.35) - 1e-3
    assert per_frame.max() <= 100 * np.exp(0.35) + 1e-3
    assert per_frame.std() > 5  # frames differ
    # The same seed redraws the same frames (a resumed epoch augments as the first run did).
    torch.manual_seed(0)
    assert torch.equal(augment_frames(frames, ranges, keep_bottom_rows=3), out)
    assert not AugmentConfig().enabled and AugmentConfig(noise=2.0).enabled
    with pytest.raises(ValueError, match=r"^task.augment.gain=3.0 is not allowed: must be in"):
        AugmentConfig(gain=3.0)


def test_an_augmented_training_augments_training_batches_only(make_cfg, store):
    from gfpas.models.cloning import load_policy_checkpoint

    augment = ["task.augment.gain=0.35", "task.augment.noise=4"]
    cfg = make_cfg(*TINY, "task.epochs=1", *augment)
    result = run_task(cfg)
    model = load_policy_checkpoint(Path(result["checkpoint"]), "retrain")
    assert model.hparams.augment == {"gain": 0.35, "contrast": 0.0, "tint": 0.0, "noise": 4.0}
    frames = torch.randint(0, 255, (4, 66, 200, 3), dtype=torch.uint8)
    model.eval()
    with torch.no_grad():
        # Driving and validation see the frames as they are; training batches are redrawn.
        assert torch.equal(model(frames), model(frames))
        assert not torch.equal(model(frames, augmented=True), model(frames))
    assert trained.state_dir_of(cfg) != trained.state_dir_of(make_cfg(*TINY, "task.epochs=1"))
