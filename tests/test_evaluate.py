"""task=evaluate: a trained policy's seeded episodes, their metrics and a GIF in MLflow."""

from __future__ import annotations

import csv
import logging
from pathlib import Path

import mlflow
import mlflow.pytorch
import numpy as np
import pytest
from omegaconf import OmegaConf
from PIL import Image

from gfpas import schema
from gfpas.models.cloning import BehaviouralCloning
from gfpas.models.closed_loop import EPISODE_COLUMNS, drive_policy
from gfpas.tasks import bc, run_task

# Three 3-second episodes (15 steps each) of the tiny network trained at preset=smoke.
TINY = [
    "task=evaluate",
    "model=tiny",
    "preset=smoke",
    "task.bc.eval_episodes=0",
    "task.episodes=3",
    "domain=target",
    "domain.episode_s=3",
]
NAMES = (
    "episodes",
    "crash_free_pct",
    "crashes",
    "crashes_per_km",
    "lane_violations",
    "lane_violations_per_km",
    "km",
    "reward_pct",
    "reward_pct_std",
)


def test_evaluates_bc_checkpoint_logs_consistent_metrics_and_a_gif(
    make_cfg, store, tmp_path, caplog
):
    cfg = make_cfg(*TINY)
    schema.validate(cfg)
    result = run_task(cfg)  # no BC of model=tiny yet: trained first
    run = store.get_run(result["run_id"])
    metrics = run.data.metrics
    assert {f"evaluate/{name}" for name in NAMES} <= metrics.keys()
    assert run.data.tags["gfpas.model"] == "tiny" and run.data.tags["gfpas.domain"] == "target"
    checkpoint = Path(result["policy"])
    assert run.data.tags["gfpas.policy"] == str(checkpoint) and checkpoint.name == "last.ckpt"

    # The same seeds driven again, episode by episode: the totals follow from the episodes.
    model = BehaviouralCloning.load_from_checkpoint(checkpoint, weights_only=True)
    domain = OmegaConf.to_container(cfg.domain, resolve=True, enum_to_str=True)
    with caplog.at_level(logging.INFO, logger="gfpas.progress"):
        again = drive_policy(model, domain, 3, cfg.seed, record=1)
    # A long drive says how far it is: its last progress line counts every episode.
    assert f"drive {cfg.domain.name} 3/3 (100.0%)" in caplog.text
    episodes = again.episodes
    assert len(episodes) == 3
    crashed = sum(episode.crashed for episode in episodes)
    assert metrics["evaluate/episodes"] == 3
    assert metrics["evaluate/crash_free_pct"] == pytest.approx(100 * (3 - crashed) / 3)
    assert metrics["evaluate/crashes"] == sum(e.counters.crashes for e in episodes) == crashed
    km = sum(episode.counters.distance_m for episode in episodes) / 1000
    assert metrics["evaluate/km"] == pytest.approx(km) and km > 0
    assert metrics["evaluate/crashes_per_km"] == pytest.approx(crashed / km)
    violations = sum(episode.counters.lane_violations for episode in episodes)
    assert metrics["evaluate/lane_violations"] == violations
    assert metrics["evaluate/lane_violations_per_km"] == pytest.approx(violations / km)
    rewards = [episode.reward_pct for episode in episodes]
    assert metrics["evaluate/reward_pct"] == pytest.approx(np.mean(rewards))
    assert metrics["evaluate/reward_pct_std"] == pytest.approx(np.std(rewards))
    assert 0 <= metrics["evaluate/reward_pct"] <= 100
    for name in NAMES:
        assert metrics[f"evaluate/{name}"] == pytest.approx(again.metrics[name])
        assert result[f"evaluate/{name}"] == pytest.approx(again.metrics[name])

    # Per road and per condition: each group's episodes add up to the totals, and each group's
    # figures follow from its own episodes.
    for key in ("road", "condition"):
        values = {getattr(episode, key) for episode in episodes}
        prefix = f"evaluate/by_{key}/"
        logged = {name[len(prefix) :].split("/")[0] for name in metrics if name.startswith(prefix)}
        assert logged == values
        for value in values:
            group = [episode for episode in episodes if getattr(episode, key) == value]
            at = f"{prefix}{value}/"
            assert metrics[at + "episodes"] == len(group)
            free = sum(not episode.crashed for episode in group)
            assert metrics[at + "crash_free_pct"] == pytest.approx(100 * free / len(group))
            assert metrics[at + "reward_pct"] == pytest.approx(
                np.mean([episode.reward_pct for episode in group])
            )
            assert metrics[at + "collisions"] == sum(e.counters.collisions for e in group)
            assert metrics[at + "off_road"] == sum(e.counters.off_road for e in group)
            assert metrics[at + "collisions"] + metrics[at + "off_road"] == len(group) - free
        assert sum(metrics[f"{prefix}{value}/episodes"] for value in values) == 3
    # These seeds draw both roads: the grouping is exercised, not one group of all.
    assert len({episode.road for episode in episodes}) == 2

    # ... and every episode as a row of the run's episodes.csv.
    local_csv = store.download_artifacts(run.info.run_id, "episodes.csv", str(tmp_path))
    with open(local_csv, newline="") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
    assert tuple(reader.fieldnames) == EPISODE_COLUMNS
    assert [int(row["seed"]) for row in rows] == [episode.seed for episode in episodes]
    for row, episode in zip(rows, episodes, strict=True):
        assert (row["road"], row["condition"]) == (episode.road, episode.condition)
        assert int(row["crashed"]) == episode.crashed
        assert int(row["collision"]) == episode.counters.collisions
        assert int(row["off_road"]) == episode.counters.off_road
        assert int(row["collision"]) + int(row["off_road"]) == int(episode.crashed)
        assert int(row["lane_violations"]) == episode.counters.lane_violations
        assert float(row["km"]) == pytest.approx(episode.counters.km)
        assert float(row["reward_pct"]) == pytest.approx(episode.reward_pct)
        assert int(row["steps"]) == episode.counters.steps
    assert Path(result["episodes_csv"]).exists()

    # The recorded frames: what the policy saw, one per step of the first episode.
    (frames,) = again.frames
    steps = episodes[0].counters.steps
    assert steps > 1 and len(frames) == steps
    assert all(f.shape == (66, 200, 3) and f.dtype == np.uint8 for f in frames)

    # ... and the run's GIF of that episode: one frame per step, upscaled 2x.
    (artifact,) = store.list_artifacts(run.info.run_id, "episodes")
    assert artifact.path == "episodes/episode-000.gif"
    local = store.download_artifacts(run.info.run_id, artifact.path, str(tmp_path))
    with Image.open(local) as gif:
        assert gif.format == "GIF" and gif.size == (400, 132)
        assert gif.n_frames == steps
        assert gif.info["duration"] == 200  # task.gif_fps=5
    assert Path(result["gif"]).exists()

    # bc's closed-loop check is the same drive, under bc's names.
    assert bc.drive(model, domain, 3, cfg.seed, cfg.progress_every_s) == {
        f"bc/eval_{name}": again.metrics[name]
        for name in (
            "episodes",
            "crash_free_pct",
            "crashes",
            "crashes_per_km",
            "lane_violations_per_km",
            "km",
            "reward_pct",
        )
    }

    # The same checkpoint named explicitly (relative to paths.root_dir): the same numbers.
    relative = checkpoint.relative_to(tmp_path)
    named = run_task(make_cfg(*TINY, f"task.policy={relative}", "task.gif_episodes=0"))
    for name in NAMES:
        assert named[f"evaluate/{name}"] == pytest.approx(again.metrics[name])
    assert named["gif"] is None and not store.list_artifacts(named["run_id"], "episodes")
    assert store.get_run(named["run_id"]).data.tags["gfpas.policy"] == str(checkpoint)

    # The BC run logged the same policy to MLflow and registered it as tiny-bc: evaluated by
    # run URI and by registry name, it drives the same episodes.
    bc_run = store.search_runs(
        [store.get_experiment_by_name("bc").experiment_id], "tags.`gfpas.model` = 'tiny'"
    )[0]
    (version,) = store.search_model_versions("name = 'tiny-bc'")
    assert version.run_id == bc_run.info.run_id and version.tags["gfpas.preset"] == "smoke"
    # Plain MLflow loads it (no gfpas loader): it drives the first episode exactly as before.
    mlflow.set_tracking_uri(store.tracking_uri)
    loaded = mlflow.pytorch.load_model(f"runs:/{bc_run.info.run_id}/policy")
    (episode,) = drive_policy(loaded, domain, 1, cfg.seed).episodes
    assert episode.reward_pct == pytest.approx(episodes[0].reward_pct)
    assert episode.counters.steps == episodes[0].counters.steps
    for uri in (f"runs:/{bc_run.info.run_id}/policy", f"models:/tiny-bc/{version.version}"):
        logged = run_task(make_cfg(*TINY, f"task.policy={uri}", "task.gif_episodes=0"))
        for name in NAMES:
            assert logged[f"evaluate/{name}"] == pytest.approx(again.metrics[name])
        tags = store.get_run(logged["run_id"]).data.tags
        assert tags["gfpas.policy"] == uri and tags["gfpas.policy_source"] == "mlflow"


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("task.episodes=0", "task.episodes=0 is not allowed: must be >= 1"),
        ("task.gif_episodes=-1", "task.gif_episodes=-1 is not allowed"),
        ("task.gif_episodes=4", r"task.gif_episodes=4 is not allowed: .*task.episodes \(3\)"),
        ("task.gif_fps=0", "task.gif_fps=0 is not allowed"),
    ],
)
def test_out_of_range_values_fail_before_any_work(make_cfg, override, message):
    cfg = make_cfg("task=evaluate", "task.episodes=3", override)
    with pytest.raises(ValueError, match=message):
        schema.validate(cfg)


def test_a_missing_checkpoint_fails_naming_its_path(make_cfg, store, tmp_path):
    missing = tmp_path / "nowhere" / "policy.ckpt"
    with pytest.raises(FileNotFoundError, match=f"no checkpoint file at {missing}"):
        run_task(make_cfg(*TINY, f"task.policy={missing}"))
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "state" / "gone.ckpt")):
        run_task(make_cfg(*TINY, "task.policy=state/gone.ckpt"))
    # It failed before any run started (and before any training).
    assert store.get_experiment_by_name("evaluate") is None
    assert not (tmp_path / "state").exists()
