"""Safe adaptation: lifetime counters, convergence, batched vs single rollouts, resume."""

from __future__ import annotations

import numpy as np
import pytest

from gfpas.adapt.lifetime import ConvergenceConfig, Lifetime, has_converged
from gfpas.adapt.loop import AdaptPlan, adapt, episode_jobs
from gfpas.adapt.policy import PolicyFamily
from gfpas.adapt.rollouts import EnvPool, ProcessRollouts, lockstep, one_at_a_time
from gfpas.driving.domains import DomainConfig
from gfpas.driving.rollout import Episode
from gfpas.driving.safety import SafetyCounters
from gfpas.es.checkpoint import Checkpointer
from gfpas.es.config import OptimizerConfig
from gfpas.es.engine import GradientFreeOptimizer
from gfpas.models.cloning import BehaviouralCloning
from gfpas.tasks import bc, run_task

ADAPT = ["task=adapt", "preset=smoke", "model=tiny", "optimizer.population=2"]
TINY = {
    "conv": [
        {
            "filter_height": 5,
            "filter_width": 5,
            "stride_height": 3,
            "stride_width": 3,
            "filters": 4,
            "max_pool": 2,
            "dropout_keep": 1.0,
        }
    ],
    "fc": [{"units": 8, "dropout_keep": 1.0}],
    "outputs": 3,
}
SHORT = {"source": DomainConfig(episode_s=2.0), "target": DomainConfig(episode_s=2.0)}


def tiny_family(seed: int = 0) -> PolicyFamily:
    import torch

    torch.manual_seed(seed)
    return PolicyFamily(BehaviouralCloning(TINY, [127.5] * 3, [64.0] * 3))


def episode(reward_pct: float, crashes: int = 0, violations: int = 0, steps: int = 10):
    counters = SafetyCounters(
        collisions=crashes,
        lane_violations=violations,
        episodes=1,
        steps=steps,
        distance_m=100.0,
        driving_time_s=steps * 0.2,
    )
    return Episode(
        0,
        "highway",
        "sunny",
        steps,
        reward=reward_pct / 100 * 2 * steps,
        crashed=bool(crashes),
        counters=counters,
    )


# --- counters and convergence ---------------------------------------------------------------


def test_lifetime_counts_every_episode():
    life = Lifetime()
    life.add([episode(50, crashes=1), episode(100)])
    life.add([episode(0, crashes=1, violations=2), episode(75, violations=1)])
    assert life.counters.crashes == 2 and life.counters.lane_violations == 3
    assert life.counters.episodes == 4 and life.counters.steps == 40
    assert life.episode_rewards == pytest.approx([50, 100, 0, 75])
    assert Lifetime.from_json(life.to_json()).to_json() == life.to_json()


def test_convergence_needs_a_full_window_at_the_level():
    cfg = ConvergenceConfig(level=100, tolerance=5, window=3)
    assert not has_converged([100, 100], cfg)  # window not full
    assert has_converged([10, 96, 100, 99], cfg)
    assert not has_converged([100, 100, 80], cfg)
    with pytest.raises(ValueError, match=r"task\.convergence\.window=0"):
        ConvergenceConfig(window=0)


class ScriptedRollouts:
    """Every member's episode scores what the script says for that iteration."""

    def __init__(self, rewards_by_iteration):
        self.rewards = list(rewards_by_iteration)
        self.calls = 0

    def __call__(self, weights, jobs):
        reward = self.rewards[min(self.calls, len(self.rewards) - 1)]
        self.calls += 1
        return [[episode(reward, crashes=int(reward < 50)) for _ in member] for member in jobs]


def test_the_loop_records_the_totals_at_convergence_and_stops(tmp_path):
    optimizer = GradientFreeOptimizer(OptimizerConfig(population=2))
    rollouts = ScriptedRollouts([20, 40, 97, 99, 99])
    plan = AdaptPlan(("target",), 1, 10, ConvergenceConfig(window=4, tolerance=5), True)
    state, life = adapt(
        optimizer, np.zeros(5, np.float32), rollouts, plan, 0, Checkpointer(tmp_path)
    )
    # 4 episodes an iteration: the last 4 are at 97 % after iteration 2.
    assert life.at_convergence["iteration"] == 2 and state.iteration == 3
    assert life.at_convergence["episodes"] == 12 and life.at_convergence["crashes"] == 8
    assert rollouts.calls == 3


def test_pairs_share_their_episodes_and_domains_are_interleaved():
    jobs = episode_jobs(7, ("source", "target"), 2)
    assert [j.domain for j in jobs] == ["source", "target", "source", "target"]
    assert len({j.seed for j in jobs}) == 4 and jobs == episode_jobs(7, ("source", "target"), 2)


# --- rollouts -------------------------------------------------------------------------------


def test_batched_and_single_rollouts_drive_identically():
    family = tiny_family()
    rng = np.random.default_rng(0)
    weights = family.flat()[None] + rng.laplace(0, 0.07, (4, family.dim)).astype(np.float32)
    jobs = [episode_jobs(s, ("source", "target"), 1) for s in (1, 1, 2, 2)]
    batched = lockstep(family, weights, jobs, EnvPool(SHORT))
    single = one_at_a_time(family, weights, jobs, EnvPool(SHORT))
    assert [[e.reward for e in m] for m in batched] == [[e.reward for e in m] for m in single]
    # Counted events are equal; distances agree to float32 rounding of the actions.
    events = ("collisions", "off_road", "lane_violations", "episodes", "steps")
    flat = [[e for m in result for e in m] for result in (batched, single)]
    for ours, reference in zip(*flat, strict=True):
        assert [getattr(ours.counters, k) for k in events] == [
            getattr(reference.counters, k) for k in events
        ]
        assert ours.counters.distance_m == pytest.approx(reference.counters.distance_m, rel=1e-5)
    pool = ProcessRollouts(family, SHORT, workers=2)
    try:
        spread = pool(weights, jobs)
    finally:
        pool.close()
    assert [[e.reward for e in m] for m in spread] == [[e.reward for e in m] for m in batched]


def test_the_policy_family_matches_the_model_it_came_from():
    import torch

    family = tiny_family()
    frames = np.random.default_rng(1).integers(0, 255, (3, 66, 200, 3), dtype=np.uint8)
    with torch.no_grad():
        direct = family.model(torch.from_numpy(frames)).numpy()
    actions = family.act(np.repeat(family.flat()[None], 3, axis=0), frames)
    assert np.allclose(actions, np.clip(direct, [-1, 0, 0], [1, 1, 1]), atol=1e-5)


# --- the task end to end --------------------------------------------------------------------


def test_adaptation_trains_its_demonstrations_first_and_logs_every_table(make_cfg, store):
    result = run_task(make_cfg(*ADAPT))
    run = store.get_run(result["run_id"])
    metrics = run.data.metrics
    assert run.data.tags["gfpas.init"] == "demo" and run.data.tags["gfpas.reward_on"] == "T"
    # The behavioural cloning it started from is the one task=bc makes for the same config.
    bc_dir = bc.state_dir_of(bc.as_bc_config(make_cfg(*ADAPT)))
    assert bc_dir == bc.state_dir_of(make_cfg("task=bc", "preset=smoke", "model=tiny"))
    assert (bc_dir / bc.RESULT_FILE).exists()
    life = result["lifetime"]
    assert metrics["adapt/total_episodes"] == life["counters"]["episodes"] == 2 * 4
    history = store.get_metric_history(run.info.run_id, "adapt/episode_reward_pct")
    assert [m.value for m in sorted(history, key=lambda m: m.step)] == pytest.approx(
        life["episode_rewards"]
    )
    crashes = store.get_metric_history(run.info.run_id, "adapt/cumulative_crashes")
    assert max(m.value for m in crashes) == metrics["adapt/total_crashes"]
    for when in ("initial", "final"):
        assert f"adapt/{when}_test_total_mse" in metrics and f"adapt/{when}_scene_brake" in metrics


def test_random_init_needs_no_behavioural_cloning(make_cfg, tmp_path):
    result = run_task(make_cfg(*ADAPT, "task.init=random", "tracking.enabled=false"))
    assert result["adapt/total_episodes"] == 8
    assert not (tmp_path / "state" / "bc").exists()


def test_a_killed_adaptation_resumes_with_exact_counters(make_cfg, monkeypatch, tmp_path):
    overrides = [*ADAPT, "task.iterations=3", "task.init=random", "tracking.enabled=false"]
    whole = run_task(make_cfg(*overrides, f"paths.state_dir={tmp_path}/whole"))
    import gfpas.adapt.loop as loop

    real = loop.GradientFreeOptimizer.tell
    calls = []

    def tell_then_die(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 3:  # killed after two checkpointed iterations, mid third
            raise KeyboardInterrupt
        return real(self, *args, **kwargs)

    monkeypatch.setattr(loop.GradientFreeOptimizer, "tell", tell_then_die)
    with pytest.raises(KeyboardInterrupt):
        run_task(make_cfg(*overrides))
    monkeypatch.setattr(loop.GradientFreeOptimizer, "tell", real)
    resumed = run_task(make_cfg(*overrides))
    assert resumed["lifetime"] == whole["lifetime"]
    assert resumed["adapt/total_crashes"] == whole["adapt/total_crashes"]


def test_adapt_config_errors_name_the_key(make_cfg):
    from gfpas.schema import validate

    with pytest.raises(ValueError, match=r"task\.reward_on=\['moon'\]"):
        validate(make_cfg(*ADAPT, "task.reward_on=[moon]"))


def test_study_experiments_compose(make_cfg):
    cfg = make_cfg("+experiment=four_case")
    assert cfg.task.name == "adapt" and cfg.optimizer.noise.value == "laplace"
    assert cfg.optimizer.scale == 0.07
    assert make_cfg("+experiment=adapt_settings").model.name == "large"
