from __future__ import annotations

import pytest

from gfpas.tasks import run_task

# The bar: >= 95 % of source-domain episodes without a crash, <= 2 violations per km.
CRASH_FREE_PCT, VIOLATIONS_PER_KM = 95.0, 2.0


def test_the_expert_meets_the_bar_over_a_few_source_episodes(make_cfg, store):
    # The slow test's bar at CI's size (the smoke preset's episodes, seconds): over four
    # episodes, 95 % crash-free means every one.
    cfg = make_cfg("task=expert_eval", "preset=smoke")
    metrics = run_task(cfg)
    assert metrics["expert_eval/episodes"] == cfg.task.episodes >= 4
    assert metrics["expert_eval/km"] > 0
    assert metrics["expert_eval/crash_free_pct"] >= CRASH_FREE_PCT
    assert metrics["expert_eval/lane_violations_per_km"] <= VIOLATIONS_PER_KM
    assert metrics["expert_eval/meets_bar"] == 1.0
    (run,) = store.search_runs([store.get_experiment_by_name("expert_eval").experiment_id])
    assert {k: run.data.metrics[k] for k in metrics} == metrics


@pytest.mark.slow
def test_expert_meets_the_bar_over_50_source_episodes(make_cfg):
    metrics = run_task(make_cfg("task=expert_eval", "preset=quick", "task.episodes=50"))
    assert metrics["expert_eval/crash_free_pct"] >= CRASH_FREE_PCT
    assert metrics["expert_eval/lane_violations_per_km"] <= VIOLATIONS_PER_KM
