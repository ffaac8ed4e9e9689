from __future__ import annotations

import pytest

from gfpas.tasks import run_task


def test_expert_eval_reports_its_bar(make_cfg, store):
    metrics = run_task(make_cfg("task=expert_eval", "preset=smoke", "task.episodes=2"))
    assert metrics["expert_eval/episodes"] == 2
    assert metrics["expert_eval/km"] > 0
    assert metrics["expert_eval/meets_bar"] in (0.0, 1.0)
    (run,) = store.search_runs([store.get_experiment_by_name("expert_eval").experiment_id])
    assert run.data.metrics["expert_eval/crash_free_pct"] == metrics["expert_eval/crash_free_pct"]


@pytest.mark.slow
def test_expert_meets_the_bar_over_50_source_episodes(make_cfg):
    # Issue bar: >= 95 % of 50 source-domain episodes without a crash, <= 2 violations per km.
    metrics = run_task(make_cfg("task=expert_eval", "preset=quick", "task.episodes=50"))
    assert metrics["expert_eval/crash_free_pct"] >= 95.0
    assert metrics["expert_eval/lane_violations_per_km"] <= 2.0
