"""Safe adaptation: lifetime counters, convergence, batched vs single rollouts, resume."""

from __future__ import annotations

import functools
import itertools
import json
import logging
import pickle

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from gfpas import schema, trained
from gfpas.adapt.calibration import calibrated_scale
from gfpas.adapt.config import Comparison, SafeguardConfig
from gfpas.adapt.lifetime import ConvergenceConfig, Lifetime, has_converged
from gfpas.adapt.loop import (
    AdaptPlan,
    AdaptStep,
    AdaptStopped,
    CentreDriven,
    adapt,
    centre_jobs,
    episode_jobs,
    paired_jobs,
)
from gfpas.adapt.policy import Parameterisation, Perturbation, PolicyFamily
from gfpas.adapt.rollouts import DrivingEvaluator, EnvPool, lockstep, one_at_a_time
from gfpas.demonstrations import ensure_dataset
from gfpas.driving.actions import LABELS
from gfpas.driving.domains import DomainConfig
from gfpas.driving.env import as_domain
from gfpas.driving.rollout import Episode
from gfpas.driving.safety import SafetyCounters
from gfpas.driving.scenes import stalled_car_frame
from gfpas.es.backends import candidates, make_backend
from gfpas.es.checkpoint import Checkpointer
from gfpas.es.config import Noise, OptimizerConfig
from gfpas.es.engine import GradientFreeOptimizer
from gfpas.models.cloning import BehaviouralCloning
from gfpas.models.closed_loop import drive_policy
from gfpas.models.data import DemoDataModule
from gfpas.tasks import run_task
from gfpas.tasks.adapt import _final_metrics, initial_policy

ADAPT = [
    "task=adapt",
    "preset=smoke",
    "model=tiny",
    "optimizer.population=2",
    "task.stop_at_convergence=false",
    # The plain safeguard: at smoke sizes the default margin can take back every step, and these
    # tests check what a kept one changes.
    "task.safeguard.margin=0",
]
# smoke: 2 iterations of 2 pairs (4 members, 1 episode each); 1 centre episode at each of
# the 3 centre evaluations (before each update and after the last); and at the 2 after the
# start, the paired safeguard's fresh episode, driven by the centre and by the one kept.
ADAPT_EPISODES = 2 * 4 + 3 + 2 * 2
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


def test_lifetime_counts_every_episode_of_the_members_and_of_the_centre():
    life = Lifetime()
    life.add([episode(50, crashes=1), episode(100)])
    life.add([episode(0, crashes=1, violations=2), episode(75, violations=1)])
    life.add([episode(90, crashes=1)], centre=True)
    assert life.counters.crashes == 3 and life.counters.lane_violations == 3
    assert life.counters.episodes == 5 and life.counters.steps == 50
    assert life.centre_counters.crashes == 1 and life.centre_counters.episodes == 1
    # The per-episode curve (Fig. 4) is the members'; the centre has its own.
    assert life.episode_rewards == pytest.approx([50, 100, 0, 75])
    assert Lifetime.from_json(life.to_json()).to_json() == life.to_json()


def test_convergence_is_the_centre_reaching_the_level():
    cfg = ConvergenceConfig(level=100, tolerance=5, window=3)
    assert has_converged(95.0, cfg) and has_converged(100.0, cfg)
    assert not has_converged(94.9, cfg)
    with pytest.raises(ValueError, match=r"task\.convergence\.window=0"):
        ConvergenceConfig(window=0)


def test_a_run_converged_at_its_start_logs_no_averaged_member_reward():
    plan = AdaptPlan(("target",), 1, 2, 10, ConvergenceConfig(window=2), True, SafeguardConfig())
    weights = Parameterisation(origin=np.zeros(3), scale=np.ones(3))
    life = Lifetime(centre_rewards=[97.0], kept_rewards=[97.0])
    life.add([episode(97)], centre=True)
    assert "adapt/final_averaged_reward_pct" not in _final_metrics(life, 1.0, plan, {}, {}, weights)
    life.add([episode(50), episode(80), episode(90)])
    metrics = _final_metrics(life, 1.0, plan, {}, {}, weights)
    assert metrics["adapt/final_averaged_reward_pct"] == pytest.approx(85.0)


class ScriptedBackend:
    """The centre (a call with no population: every member is the current iterate) scores
    what the script says for the iteration; the perturbed members score 98-99 %, so only the
    centre can converge."""

    def __init__(self, centre_rewards):
        self.centre_rewards = list(centre_rewards)
        self.centre_calls = 0
        self.member_calls = 0
        self.centre_weights = []
        self.member_centres = []
        self.kill_at_member_call = None

    def evaluate_chunks(self, center, population, jobs):
        if population is None:  # the centre, once a job
            reward = self.centre_rewards[min(self.centre_calls, len(self.centre_rewards) - 1)]
            self.centre_calls += 1
            self.centre_weights.append(np.array(center))
            return [[episode(reward, crashes=int(reward < 50)) for _ in member] for member in jobs]
        self.member_calls += 1  # 99 % and 98 % in turn: + and − of each pair differ
        if self.member_calls == self.kill_at_member_call:
            raise KeyboardInterrupt
        self.member_centres.append(np.array(center))
        return [[episode(99.0 - j % 2) for _ in member] for j, member in enumerate(jobs)]


def test_the_centre_is_driven_every_iteration_and_decides_convergence(tmp_path):
    optimizer = GradientFreeOptimizer(OptimizerConfig(population=2))
    rollouts = ScriptedBackend([20, 40, 97, 99])
    guard = SafeguardConfig(compare="fixed")
    plan = AdaptPlan(("target",), 1, 2, 10, ConvergenceConfig(tolerance=5), True, guard)
    records = []
    state, life = adapt(
        optimizer, 5, rollouts, plan, 0, Checkpointer(tmp_path), observe=records.append
    )
    # The members scored 99 % from the start; the centre reached 97 % at iteration 2.
    assert life.centre_rewards == pytest.approx([20, 40, 97])
    assert life.at_convergence["iteration"] == 2 and state.iteration == 2
    assert rollouts.centre_calls == 3 and rollouts.member_calls == 2
    # Every episode counts: 2 iterations × 4 members + 3 centre evaluations × 2 episodes.
    assert life.counters.episodes == 8 + 6 and life.centre_counters.episodes == 6
    assert life.at_convergence["crashes"] == 4  # the centre's 20 % and 40 % episodes
    # The loop's records, in order: each centre drive, each update (with its members'
    # episodes), then the stop.
    assert [type(r) for r in records] == [
        CentreDriven,
        AdaptStep,
        CentreDriven,
        AdaptStep,
        CentreDriven,
        AdaptStopped,
    ]
    centre = [r.reward_pct for r in records if isinstance(r, CentreDriven)]
    assert centre == pytest.approx([20, 40, 97])
    steps = [r for r in records if isinstance(r, AdaptStep)]
    assert [r.info.iteration for r in steps] == [0, 1]
    for step in steps:
        np.testing.assert_allclose(step.member_rewards_pct, [99, 98, 99, 98])
    # The centre driven is the current iterate: the start, then each update's result.
    assert np.array_equal(rollouts.centre_weights[0], np.zeros(5))
    assert not np.array_equal(rollouts.centre_weights[1], rollouts.centre_weights[0])
    # A finished run resumed does not drive again.
    again = ScriptedBackend([99])
    adapt(optimizer, 5, again, plan, 0, Checkpointer(tmp_path))
    assert again.centre_calls == again.member_calls == 0


def guarded_plan(iterations: int, compare: str = "fixed") -> AdaptPlan:
    return AdaptPlan(
        ("target",),
        1,
        2,
        iterations,
        ConvergenceConfig(),
        True,
        SafeguardConfig(shrink=0.5, compare=compare),
    )


def test_the_safeguard_takes_back_a_step_that_made_the_centre_worse(tmp_path, caplog):
    optimizer = GradientFreeOptimizer(OptimizerConfig(population=2, step="sgd", a=0.01))
    # The centre drives 50 % at the start, 40 % after the first step (taken back), 60 % after
    # the second (kept) and 55 % after the third (taken back: the run returns the 60 % one).
    rollouts = ScriptedBackend([50, 40, 60, 55])
    records = []
    with caplog.at_level(logging.INFO, logger="gfpas.adapt.loop"):
        state, life = adapt(
            optimizer, 5, rollouts, guarded_plan(3), 0, Checkpointer(tmp_path),
            observe=records.append,
        )  # fmt: skip
    # The log says each decision, a step kept as a step taken back.
    decisions = [line for line in caplog.messages if line.startswith("iteration ")]
    assert [line.rsplit(": ", 1)[-1] for line in decisions] == [
        "step taken back, step scale 0.5", "step kept", "step taken back, step scale 0.25"
    ]  # fmt: skip
    assert decisions[1] == "iteration 2: centre reward 60.0 % (best kept 50.0 %): step kept"
    assert life.centre_rewards == pytest.approx([50, 40, 60, 55])
    assert life.kept_rewards == pytest.approx([50, 50, 60, 60])
    assert life.undone_steps == 2
    # The fixed episodes of the start and of the kept centre (the 60 % one, not the last 55 %
    # one driven), episode by episode: the final metrics pair them for the gain's error.
    assert life.start_centre_episode_rewards == pytest.approx([50, 50])
    assert life.kept_centre_episode_rewards == pytest.approx([60, 60])
    drives = [r for r in records if isinstance(r, CentreDriven)]
    assert [r.undone for r in drives] == [False, True, False, True]
    assert [r.kept_reward_pct for r in drives] == pytest.approx([50, 50, 60, 60])
    assert [r.step_scale for r in drives] == [1.0, 0.5, 0.5, 0.25]
    # The step after the one taken back starts from the start again, at half the step size.
    assert np.array_equal(rollouts.member_centres[1], np.zeros(5))
    steps = [r for r in records if isinstance(r, AdaptStep)]
    assert [r.info.step_size for r in steps] == pytest.approx([0.01, 0.005, 0.005])
    # The run ends on the kept centre (the 60 % one), not on the last one driven.
    assert np.array_equal(state.theta, rollouts.centre_weights[2])
    assert state.step_scale == 0.25
    # Every episode still counts, the ones of the steps taken back too.
    assert life.counters.episodes == 3 * 4 + 4 * 2


def test_after_a_step_kept_the_step_grows_back_but_never_past_the_schedules(tmp_path):
    optimizer = GradientFreeOptimizer(OptimizerConfig(population=2, step="sgd", a=0.01))
    # Taken back (40), then kept twice (60, 65): the step halves, then doubles back to 1.
    plan = AdaptPlan(
        ("target",),
        1,
        2,
        3,
        ConvergenceConfig(),
        True,
        SafeguardConfig(shrink=0.5, grow=2.0, compare="fixed"),
    )
    records = []
    adapt(
        optimizer,
        5,
        ScriptedBackend([50, 40, 60, 65]),
        plan,
        0,
        Checkpointer(tmp_path),
        observe=records.append,
    )
    drives = [r for r in records if isinstance(r, CentreDriven)]
    assert [r.undone for r in drives] == [False, True, False, False]
    assert [r.step_scale for r in drives] == [1.0, 0.5, 1.0, 1.0]
    steps = [r for r in records if isinstance(r, AdaptStep)]
    assert [r.info.step_size for r in steps] == pytest.approx([0.01, 0.005, 0.01])


def test_a_step_taken_back_takes_adams_moments_back_too(tmp_path):
    optimizer = GradientFreeOptimizer(OptimizerConfig(population=2, step="adam"))
    # Kept, taken back, and the run stops on the centre kept at the start.
    state, life = adapt(
        optimizer, 5, ScriptedBackend([50, 40]), guarded_plan(1), 0, Checkpointer(tmp_path)
    )
    assert life.undone_steps == 1
    assert np.array_equal(state.theta, np.zeros(5))
    assert np.array_equal(state.adam_m, np.zeros(5)) and np.array_equal(state.adam_v, np.zeros(5))


def test_without_the_safeguard_every_step_is_kept(tmp_path):
    optimizer = GradientFreeOptimizer(OptimizerConfig(population=2, step="sgd", a=0.01))
    rollouts = ScriptedBackend([50, 40, 60, 55])
    plan = AdaptPlan(
        ("target",), 1, 2, 3, ConvergenceConfig(), True, SafeguardConfig(enabled=False)
    )
    state, life = adapt(optimizer, 5, rollouts, plan, 0, Checkpointer(tmp_path))
    assert life.kept_rewards == pytest.approx([50, 40, 60, 55]) and life.undone_steps == 0
    assert life.kept_centre_episode_rewards == pytest.approx([55, 55])  # the last one driven
    assert np.array_equal(state.theta, rollouts.centre_weights[3]) and state.step_scale == 1.0


class EpisodeScriptBackend(ScriptedBackend):
    """ScriptedBackend whose centre drives score the script's rewards episode by episode
    (one list per drive, one reward per fixed episode)."""

    def evaluate_chunks(self, center, population, jobs):
        if population is not None:
            return super().evaluate_chunks(center, population, jobs)
        rewards = self.centre_rewards[min(self.centre_calls, len(self.centre_rewards) - 1)]
        self.centre_calls += 1
        assert len(rewards) == len(jobs)  # one member per fixed episode
        return [[episode(reward)] for reward in rewards]


def test_the_centres_gain_pairs_the_start_and_the_kept_centre_episode_by_episode(tmp_path):
    from gfpas.tasks.adapt import paired_gain

    optimizer = GradientFreeOptimizer(OptimizerConfig(population=2, step="sgd", a=0.01))
    # Start 40 and 60; the first step drives 90 and 70 (kept), the second 80 and 10 (taken
    # back: 45 is below the kept 80).
    rollouts = EpisodeScriptBackend([[40, 60], [90, 70], [80, 10]])
    _, life = adapt(optimizer, 5, rollouts, guarded_plan(2), 0, Checkpointer(tmp_path))
    assert life.kept_rewards == pytest.approx([50, 80, 80])
    assert life.start_centre_episode_rewards == [40, 60]
    assert life.kept_centre_episode_rewards == [90, 70]
    gain = paired_gain(
        life.start_centre_episode_rewards, life.kept_centre_episode_rewards, "centre"
    )
    assert gain == {
        "centre_reward_gain_pct": pytest.approx(30.0),  # = 80 − 50, the means' difference
        "centre_reward_gain_se_pct": pytest.approx(np.std([50, 10], ddof=1) / np.sqrt(2)),
        "centre_episodes_better": 2,
        "centre_episodes_worse": 0,
    }
    # A checkpoint written before the per-episode rewards were kept resumes without them.
    old = life.to_json()
    del old["start_centre_episode_rewards"], old["kept_centre_episode_rewards"]
    assert Lifetime.from_json(old).kept_centre_episode_rewards == []


def test_a_guarded_run_killed_and_resumed_ends_where_an_uninterrupted_one_does(tmp_path):
    optimizer = GradientFreeOptimizer(OptimizerConfig(population=2, step="sgd", a=0.01))
    whole, whole_life = adapt(
        optimizer,
        5,
        ScriptedBackend([50, 40, 60, 55]),
        guarded_plan(3),
        0,
        Checkpointer(tmp_path / "whole"),
    )
    # Killed in the third step, after the second (the one from the kept start) was saved.
    killed = ScriptedBackend([50, 40, 60])
    killed.kill_at_member_call = 3
    checkpointer = Checkpointer(tmp_path / "killed")
    with pytest.raises(KeyboardInterrupt):
        adapt(optimizer, 5, killed, guarded_plan(3), 0, checkpointer)
    assert checkpointer.load().step_scale == 0.5
    resumed, life = adapt(optimizer, 5, ScriptedBackend([60, 55]), guarded_plan(3), 0, checkpointer)
    assert np.array_equal(resumed.theta, whole.theta) and resumed.step_scale == 0.25
    assert life.to_json() == whole_life.to_json()  # the kept centre's episodes too
    assert life.undone_steps == whole_life.undone_steps == 2


class SplitBackend:
    """The centre's fixed episodes score 50 + `fixed_gain` × |θ|₁, any other episode of the
    centre 50 + `fresh_gain` × |θ|₁: a step can suit the fixed episodes and drive worse
    elsewhere. The members score 99 % and 98 % in turn, as in ScriptedBackend."""

    # The fixed episodes of a run with seed 0, reward on the target, 2 centre episodes.
    FIXED = tuple(job.seed for job in centre_jobs(0, ("target",), 2))

    def __init__(self, fixed_gain, fresh_gain, kill_at_member_call=None):
        self.fixed_seeds = set(self.FIXED)
        self.gains = fixed_gain, fresh_gain
        self.centre_drives = []  # (θ, the seeds driven)
        self.member_calls = 0
        self.kill_at_member_call = kill_at_member_call

    def evaluate_chunks(self, center, population, jobs):
        if population is not None:
            self.member_calls += 1
            if self.member_calls == self.kill_at_member_call:
                raise KeyboardInterrupt
            return [[episode(99.0 - j % 2) for _ in member] for j, member in enumerate(jobs)]
        seeds = [job.seed for member in jobs for job in member]
        self.centre_drives.append((np.array(center), seeds))
        size = float(np.abs(center).sum())
        return [
            [episode(50 + self.gains[job.seed not in self.fixed_seeds] * size) for job in member]
            for member in jobs
        ]


def test_the_paired_safeguard_judges_a_step_on_fresh_episodes_not_the_fixed_ones(tmp_path):
    optimizer = GradientFreeOptimizer(OptimizerConfig(population=2, step="sgd", a=0.01))
    fixed = list(SplitBackend.FIXED)

    def run(compare, fresh_gain):
        plan = AdaptPlan(
            ("target",), 1, 2, 3, ConvergenceConfig(), True, SafeguardConfig(compare=compare)
        )
        backend = SplitBackend(fixed_gain=100.0, fresh_gain=fresh_gain)
        records = []
        state, life = adapt(
            optimizer,
            5,
            backend,
            plan,
            0,
            Checkpointer(tmp_path / f"{compare}{fresh_gain}"),
            observe=records.append,
        )
        return state, life, backend, [r for r in records if isinstance(r, CentreDriven)]

    # Every step drives better on the fixed episodes and worse on fresh ones.
    state, life, backend, drives = run("fixed", -100.0)
    assert life.undone_steps == 0 and np.abs(state.theta).sum() > 0
    assert all(np.isnan(r.paired_margin_pct) for r in drives)
    state, life, backend, drives = run("paired", -100.0)
    assert [r.undone for r in drives] == [False, True, True, True]
    assert np.array_equal(state.theta, np.zeros(5)) and state.step_scale == 0.125
    assert all(r.paired_margin_pct < 0 for r in drives[1:]) and np.isnan(
        drives[0].paired_margin_pct
    )
    # After the start, each iteration drives the fixed episodes, then the step's centre and the
    # kept one (the start) on the same fresh seeds, new at each iteration; all of it counts.
    assert len(backend.centre_drives) == 1 + 3 * 3
    for i in range(1, 4):
        (_, on_fixed), (theta, fresh), (kept, fresh_kept) = backend.centre_drives[
            3 * i - 2 : 3 * i + 1
        ]
        assert on_fixed == fixed and fresh == fresh_kept
        assert fresh == [job.seed for job in paired_jobs(0, i, ("target",), 2)]
        assert not set(fresh) & set(fixed) and np.array_equal(kept, np.zeros(5))
        assert not np.array_equal(theta, kept)
    assert life.centre_counters.episodes == 2 + 3 * 3 * 2
    # Where the step drives better on fresh episodes too, the paired safeguard keeps it.
    state, life, backend, drives = run("paired", 100.0)
    assert life.undone_steps == 0 and all(r.paired_margin_pct > 0 for r in drives[1:])


_RUNS = itertools.count()


def centre_drives_around_one_step(tmp_path, guard, backend, centre_episodes=2):
    """The centre's drives at the start and after one SGD step, under `guard`."""
    optimizer = GradientFreeOptimizer(OptimizerConfig(population=2, step="sgd", a=0.01))
    plan = AdaptPlan(("target",), 1, centre_episodes, 1, ConvergenceConfig(), True, guard)
    records = []
    # A directory of its own: a checkpoint left by an earlier call would be resumed.
    directory = tmp_path / f"run{next(_RUNS)}"
    adapt(optimizer, 5, backend, plan, 0, Checkpointer(directory), observe=records.append)
    start, after = [r for r in records if isinstance(r, CentreDriven)]
    return start, after


@pytest.mark.parametrize("compare", ["paired", "fixed"])
def test_a_margin_keeps_only_a_step_that_gains_at_least_the_margin(tmp_path, compare):
    def first_drive_after_a_step(margin):
        # Every step drives better, on fixed and on fresh episodes alike.
        guard = SafeguardConfig(compare=compare, margin=margin)
        backend = SplitBackend(fixed_gain=100.0, fresh_gain=100.0)
        start, after = centre_drives_around_one_step(tmp_path, guard, backend)
        gain = (
            after.paired_margin_pct if compare == "paired" else after.reward_pct - start.reward_pct
        )
        return gain, after.undone

    gain, undone = first_drive_after_a_step(0.0)
    assert gain > 0 and not undone
    assert first_drive_after_a_step(gain * 0.9) == (pytest.approx(gain), False)
    assert first_drive_after_a_step(gain * 1.1) == (pytest.approx(gain), True)


class WeightedFreshBackend(SplitBackend):
    """SplitBackend whose i-th fresh episode scores 50 + weights[i % len(weights)] ×
    `fresh_gain` × |θ|₁: the paired differences' spread is set by the weights."""

    def __init__(self, weights, centre_episodes, fixed_gain=100.0, fresh_gain=100.0):
        super().__init__(fixed_gain, fresh_gain)
        self.weights = weights
        self.fixed_seeds = {job.seed for job in centre_jobs(0, ("target",), centre_episodes)}

    def evaluate_chunks(self, center, population, jobs):
        driven = super().evaluate_chunks(center, population, jobs)
        seeds = [job.seed for member in jobs for job in member]
        if population is not None or set(seeds) <= self.fixed_seeds:
            return driven
        size = float(np.abs(center).sum())
        gain = self.gains[1] * size
        return [
            [episode(50 + self.weights[i % len(self.weights)] * gain)] for i in range(len(seeds))
        ]


def test_an_error_margin_keeps_a_step_by_its_gain_against_the_paired_differences_spread(
    tmp_path,
):
    def first_drive_after_a_step(errors, fresh_gain=100.0):
        # Fresh differences 3g and −g: mean g, standard deviation 2√2·g, standard error 2g.
        backend = WeightedFreshBackend([3.0, -1.0], 2, fresh_gain=fresh_gain)
        guard = SafeguardConfig(compare="paired", errors=errors)
        return centre_drives_around_one_step(tmp_path, guard, backend)[1]

    after = first_drive_after_a_step(0.4)
    assert after.paired_margin_pct > 0
    assert after.paired_error_pct == pytest.approx(2 * after.paired_margin_pct)
    assert not after.undone  # g ≥ 0.4 × 2g
    assert first_drive_after_a_step(0.6).undone  # g < 0.6 × 2g
    # A step that gains nothing on the fresh episodes is no evidence of a gain: taken back.
    assert first_drive_after_a_step(0.0001, fresh_gain=0.0).undone
    assert not first_drive_after_a_step(0.0, fresh_gain=0.0).undone  # the plain safeguard


def test_a_gain_in_one_fresh_episode_alone_is_not_over_one_standard_error(tmp_path):
    # Of 7 fresh episodes only the first drives better after a step.
    backend = WeightedFreshBackend([1.0, 0, 0, 0, 0, 0, 0], 7)
    guard = SafeguardConfig(compare="paired", errors=1.0)
    after = centre_drives_around_one_step(tmp_path, guard, backend, centre_episodes=7)[1]
    assert after.paired_margin_pct > 0
    assert after.paired_error_pct == pytest.approx(after.paired_margin_pct)
    assert after.undone


def test_a_step_the_paired_safeguard_takes_back_does_not_converge(tmp_path):
    optimizer = GradientFreeOptimizer(OptimizerConfig(population=2, step="sgd", a=0.01))
    # Each step drives the fixed episodes far above the convergence level, and fresh ones worse.
    worse = SplitBackend(fixed_gain=1e5, fresh_gain=-100.0)
    state, life = adapt(
        optimizer, 5, worse, guarded_plan(2, "paired"), 0, Checkpointer(tmp_path / "w")
    )
    assert max(life.centre_rewards) > 95 and life.undone_steps == 2
    assert life.at_convergence is None and np.array_equal(state.theta, np.zeros(5))
    # Where the fresh episodes agree, the first step is kept and the run converges on it.
    better = SplitBackend(fixed_gain=1e5, fresh_gain=100.0)
    state, life = adapt(
        optimizer, 5, better, guarded_plan(2, "paired"), 0, Checkpointer(tmp_path / "b")
    )
    assert life.at_convergence["iteration"] == 1 and life.undone_steps == 0


def test_a_paired_run_killed_and_resumed_ends_where_an_uninterrupted_one_does(tmp_path):
    optimizer = GradientFreeOptimizer(OptimizerConfig(population=2, step="sgd", a=0.01))
    whole_backend = SplitBackend(fixed_gain=100.0, fresh_gain=-100.0)
    whole, whole_life = adapt(
        optimizer, 5, whole_backend, guarded_plan(3, "paired"), 0, Checkpointer(tmp_path / "whole")
    )
    checkpointer = Checkpointer(tmp_path / "killed")
    killed = SplitBackend(fixed_gain=100.0, fresh_gain=-100.0, kill_at_member_call=3)
    with pytest.raises(KeyboardInterrupt):
        adapt(optimizer, 5, killed, guarded_plan(3, "paired"), 0, checkpointer)
    resumed_backend = SplitBackend(fixed_gain=100.0, fresh_gain=-100.0)
    resumed, life = adapt(optimizer, 5, resumed_backend, guarded_plan(3, "paired"), 0, checkpointer)
    assert np.array_equal(resumed.theta, whole.theta) and resumed.step_scale == whole.step_scale
    assert life.to_json() == whole_life.to_json() and life.undone_steps == 3
    # The resumed run drove what the uninterrupted one drove from there: the same fresh seeds,
    # against the same kept centre (restored from the checkpoint).
    tail = whole_backend.centre_drives[-len(resumed_backend.centre_drives) :]
    for (theta, seeds), (theta_again, seeds_again) in zip(
        tail, resumed_backend.centre_drives, strict=True
    ):
        assert seeds == seeds_again and np.array_equal(theta, theta_again)


def test_a_bad_safeguard_value_names_the_key():
    with pytest.raises(ValueError, match=r"task\.safeguard\.shrink=0 .*\(0, 1\]"):
        SafeguardConfig(shrink=0)
    with pytest.raises(ValueError, match=r"task\.safeguard\.tolerance=-1"):
        SafeguardConfig(tolerance=-1)
    with pytest.raises(ValueError, match=r"task\.safeguard\.margin=-1"):
        SafeguardConfig(margin=-1)
    with pytest.raises(ValueError, match=r"task\.safeguard\.margin=3 with tolerance=1 .*one of"):
        SafeguardConfig(margin=3, tolerance=1)
    with pytest.raises(ValueError, match=r"task\.safeguard\.errors=-1"):
        SafeguardConfig(errors=-1)
    with pytest.raises(ValueError, match=r"task\.safeguard\.errors=1 with tolerance=2"):
        SafeguardConfig(errors=1, tolerance=2)
    with pytest.raises(ValueError, match=r"task\.safeguard\.errors=1 with compare='fixed'"):
        SafeguardConfig(errors=1, compare="fixed")
    with pytest.raises(ValueError, match=r"task\.safeguard\.grow=0\.5 .*>= 1"):
        SafeguardConfig(grow=0.5)
    with pytest.raises(ValueError, match=r"task\.safeguard\.compare='best' .*'fixed', 'paired'"):
        SafeguardConfig(compare="best")
    assert SafeguardConfig(compare="paired").compare is Comparison.paired


def test_layer_relative_perturbations_scale_with_each_layers_weights():
    family = tiny_family()
    with __import__("torch").no_grad():
        family.model.net[0].weight.mul_(10.0)  # one layer ten times larger than it was
    scales = family.layer_scales()
    named = list(family.model.named_parameters())
    offset = 0
    for name, p in named:
        piece = scales[offset : offset + p.numel()]
        offset += p.numel()
        layer = name.rpartition(".")[0]
        weight = dict(named)[f"{layer}.weight"].detach()
        assert np.allclose(piece, max(float(weight.pow(2).mean().sqrt()), 1e-3), rtol=1e-5), name
    relative = Parameterisation.of(family, Perturbation.layer_relative)
    absolute = Parameterisation.of(family, Perturbation.absolute)
    z = np.random.default_rng(0).laplace(0, 0.05, family.dim).astype(np.float32)
    moved = relative.weights(z) - relative.origin
    # Relative to each weight's layer scale, the move is z itself, whatever the layer's size.
    assert np.allclose(moved / scales, z, atol=1e-6)
    assert np.allclose(absolute.weights(z) - absolute.origin, z, atol=1e-6)
    first = named[0][1].numel()
    assert np.sqrt(np.mean(moved[:first] ** 2)) > 5 * np.sqrt(np.mean(moved[first:] ** 2))


@pytest.mark.parametrize("perturbation", list(Perturbation))
def test_last_layers_moves_only_the_weights_of_the_policys_last_layers(perturbation):
    family = tiny_family()
    layers = family.layers()
    named = list(family.model.named_parameters())
    assert layers == list(dict.fromkeys(name.rpartition(".")[0] for name, _ in named))
    everything = Parameterisation.of(family, perturbation)
    last_two = Parameterisation.of(family, perturbation, last_layers=2)
    z = np.random.default_rng(0).laplace(0, 0.05, family.dim).astype(np.float32)
    moved = last_two.weights(z) - last_two.origin
    offset = 0
    for name, p in named:
        piece = slice(offset, offset + p.numel())
        offset += p.numel()
        if name.rpartition(".")[0] in layers[-2:]:
            # The adapted layers move exactly as they would with every layer adapted.
            assert np.allclose(moved[piece], (everything.weights(z) - everything.origin)[piece])
            assert np.abs(moved[piece]).max() > 0, name
        else:
            assert not moved[piece].any(), name
    every_layer = Parameterisation.of(family, perturbation, last_layers=len(layers))
    assert np.array_equal(every_layer.scale, everything.scale)
    with pytest.raises(
        ValueError, match=rf"task\.last_layers={len(layers) + 1} .* {len(layers)} layers"
    ):
        Parameterisation.of(family, perturbation, last_layers=len(layers) + 1)


def test_last_layers_is_checked_at_composition(make_cfg):
    with pytest.raises(ValueError, match=r"task\.last_layers=0 is not allowed"):
        schema.validate(make_cfg(*ADAPT, "task.last_layers=0"))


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


def test_a_family_acts_on_device_weights_as_on_an_array_and_pickles_without_its_copy():
    family = tiny_family()
    rng = np.random.default_rng(0)
    weights = family.flat()[None] + rng.laplace(0, 0.07, (3, family.dim)).astype(np.float32)
    frames = rng.integers(0, 256, (3, 66, 200, 3), dtype=np.uint8)
    assert np.array_equal(
        family.act(family.on_device(weights), frames), family.act(weights, frames)
    )
    # On the CPU the family acts with its own model; a copy made for a GPU stays in the
    # process that made it (a spawned worker builds its own).
    assert family.acting_model is family.model
    family._acting = "a copy on a device"
    assert pickle.loads(pickle.dumps(family))._acting is None


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a GPU that torch sees")
def test_a_family_acts_on_a_gpu_as_on_the_cpu():
    cpu = tiny_family()
    gpu = PolicyFamily(cpu.model, device="cuda")
    rng = np.random.default_rng(0)
    weights = cpu.flat()[None] + rng.laplace(0, 0.07, (4, cpu.dim)).astype(np.float32)
    frames = rng.integers(0, 256, (4, 66, 200, 3), dtype=np.uint8)
    on_gpu = gpu.act(gpu.on_device(weights), frames)
    assert gpu.acting_model is not cpu.model and next(gpu.model.parameters()).device.type == "cpu"
    assert np.allclose(on_gpu, cpu.act(weights, frames), atol=1e-4)


def driven_here_and_on(backend_of, members: int = 4, together: bool = True):
    """A perturbed population of the tiny policy (and its centre, repeated) driven here by a
    lockstep DrivingEvaluator and on the backend `backend_of(setup)` makes, whose evaluator
    drives in lockstep (`together`) or one policy at a time: (here, there) rewards."""
    family = tiny_family()
    parameterisation = Parameterisation.of(family, Perturbation.layer_relative)
    optimizer = GradientFreeOptimizer(OptimizerConfig(population=members // 2, scale=0.2))
    population, _ = optimizer.ask(optimizer.init(np.full(family.dim, 0.1, np.float32), seed=0))
    jobs = [episode_jobs(s, ("source", "target"), 1) for s in population.seeds]
    setup = functools.partial(DrivingEvaluator, family, parameterisation, SHORT, together)
    here = DrivingEvaluator(family, parameterisation, SHORT)
    centre_jobs = [[job] for job in jobs[0]]
    expected = (
        here(candidates(population.center, population, range(members)), jobs),
        here(candidates(population.center, None, range(len(centre_jobs))), centre_jobs),
    )
    with backend_of(setup) as backend:
        found = (
            backend.evaluate_chunks(population.center, population, jobs),
            backend.evaluate_chunks(population.center, None, centre_jobs),
        )

    def rewards(result):
        return [[(e.reward, e.counters.steps) for e in member] for member in result]

    return [rewards(r) for r in expected], [rewards(r) for r in found]


@pytest.mark.parametrize(
    ("kind", "together"), [("serial", True), ("process", True), ("process", False)]
)
def test_a_backend_drives_the_members_and_the_centre_that_the_evaluator_drives_here(kind, together):
    """The workers form each member's candidate from shared memory and its weights through
    the parameterisation, as this process does: the same episodes, member for member, in
    lockstep or (the reference rollout, on any backend) one policy at a time."""
    here, there = driven_here_and_on(lambda setup: make_backend(kind, 2, setup=setup), 4, together)
    assert there == here


def test_the_policy_family_matches_the_model_it_came_from():
    import torch

    family = tiny_family()
    frames = np.random.default_rng(1).integers(0, 255, (3, 66, 200, 3), dtype=np.uint8)
    with torch.no_grad():
        direct = family.model(torch.from_numpy(frames)).numpy()
    actions = family.act(np.repeat(family.flat()[None], 3, axis=0), frames)
    assert np.allclose(actions, np.clip(direct, [-1, 0, 0], [1, 1, 1]), atol=1e-5)


def test_loading_weights_copies_them_into_the_models_own_parameters():
    """A parameter left as a view of the loaded vector aliases the caller's array and sits at
    another memory alignment, where convolutions sum in another order (a BC checkpoint drove
    other episodes into crashes that way): load copies, as a checkpoint load does."""
    family = tiny_family()
    storages = [p.untyped_storage().data_ptr() for p in family.model.parameters()]
    weights = family.flat() + 1.0
    loaded = weights.copy()
    model = family.load(weights)
    assert [p.untyped_storage().data_ptr() for p in model.parameters()] == storages
    weights[:] = 0.0  # the caller's array stays the caller's
    assert np.array_equal(family.flat(), loaded)


# --- the task end to end --------------------------------------------------------------------


def test_adaptation_trains_its_demonstrations_first_and_logs_every_table(make_cfg, store):
    result = run_task(make_cfg(*ADAPT))
    run = store.get_run(result["run_id"])
    metrics = run.data.metrics
    assert run.data.tags["gfpas.init"] == "demo" and run.data.tags["gfpas.reward_on"] == "T"
    # The behavioural cloning it started from is the one task=bc makes for the same config.
    bc_dir = trained.state_dir_of(trained.as_bc_config(make_cfg(*ADAPT)))
    assert bc_dir == trained.state_dir_of(make_cfg("task=bc", "preset=smoke", "model=tiny"))
    assert (bc_dir / trained.RESULT_FILE).exists()
    life = result["lifetime"]
    assert metrics["adapt/total_episodes"] == life["counters"]["episodes"] == ADAPT_EPISODES
    centre = store.get_metric_history(run.info.run_id, "adapt/centre_reward_pct")
    assert [m.value for m in sorted(centre, key=lambda m: m.step)] == pytest.approx(
        life["centre_rewards"]
    )
    assert metrics["adapt/initial_centre_reward_pct"] == life["centre_rewards"][0]
    assert metrics["adapt/final_centre_reward_pct"] == life["kept_rewards"][-1]
    assert metrics["adapt/last_driven_centre_reward_pct"] == life["centre_rewards"][-1]
    # The centre's gain, paired over its fixed episodes, is the difference of its two means;
    # smoke drives one centre episode, which has no standard error (the paired spread is
    # tested on several episodes above).
    assert metrics["adapt/centre_reward_gain_pct"] == pytest.approx(
        metrics["adapt/final_centre_reward_pct"] - metrics["adapt/initial_centre_reward_pct"]
    )
    assert (
        len(life["start_centre_episode_rewards"]) == len(life["kept_centre_episode_rewards"]) == 1
    )
    assert np.isnan(metrics["adapt/centre_reward_gain_se_pct"])
    # The adapted policy is a checkpoint that loads like a BC one (task=evaluate drives it).
    adapted = BehaviouralCloning.load_from_checkpoint(result["policy"], weights_only=True)
    assert sum(p.numel() for p in adapted.parameters()) == metrics["adapt/params"]
    assert metrics["adapt/adapted_params"] == metrics["adapt/params"]  # every layer
    history = store.get_metric_history(run.info.run_id, "adapt_episode/reward_pct")
    assert [m.value for m in sorted(history, key=lambda m: m.step)] == pytest.approx(
        life["episode_rewards"]
    )
    crashes = store.get_metric_history(run.info.run_id, "adapt/cumulative_crashes")
    assert max(m.value for m in crashes) == metrics["adapt/total_crashes"]
    # Tables 4 and 5, recomputed: before adaptation from the BC checkpoint, after from the
    # saved policy, both on the same target test split, braking scene and target episodes.
    cfg = make_cfg(*ADAPT)
    root = ensure_dataset(cfg.task.bc.data, cfg.seed, cfg.paths.data_dir, cfg.progress_every_s)
    test = DemoDataModule(root, batch_size=256).test_dataloader()
    target = OmegaConf.to_container(cfg.task.bc.data.target, resolve=True)
    scene = stalled_car_frame(
        as_domain({**target, "episode_s": cfg.task.episode_s}), cfg.task.scene_condition
    )
    # The closed-loop test drives task=evaluate's target episodes, at the domain's own length.
    evaluated = make_cfg("task=evaluate", "domain=target", "preset=smoke")
    assert cfg.task.target_test_episodes == evaluated.task.episodes
    assert target == OmegaConf.to_container(evaluated.domain, resolve=True)
    initial = BehaviouralCloning.load_from_checkpoint(bc_dir / "last.ckpt", weights_only=True)
    rewards = {}
    for when, policy in (("initial", initial), ("final", adapted)):
        for name, loss in policy.split_losses(test).items():
            assert metrics[f"adapt/{when}_test_{name}_mse"] == pytest.approx(loss), (when, name)
        family = PolicyFamily(policy)
        prediction = family.act(family.flat()[None], scene[None])[0]
        for index, label in enumerate(LABELS):
            assert metrics[f"adapt/{when}_scene_{label}"] == pytest.approx(prediction[index])
        driven = drive_policy(policy, target, cfg.task.target_test_episodes, cfg.seed)
        assert metrics[f"adapt/{when}_target_reward_pct"] == pytest.approx(
            driven.metrics["reward_pct"]
        )
        assert metrics[f"adapt/{when}_target_km"] == pytest.approx(driven.metrics["km"])
        rewards[when] = np.array([episode.reward_pct for episode in driven.episodes])
    gain = rewards["final"] - rewards["initial"]
    assert metrics["adapt/target_reward_gain_pct"] == pytest.approx(gain.mean())
    assert metrics["adapt/target_episodes_better"] == np.count_nonzero(gain > 0)
    assert metrics["adapt/target_episodes_worse"] == np.count_nonzero(gain < 0)
    # Table 4's BC column is Table 2's test loss of the same checkpoint, on the same split.
    result = json.loads((bc_dir / trained.RESULT_FILE).read_text())
    assert metrics["adapt/initial_test_total_mse"] == pytest.approx(
        result["bc/test_total_mse"], rel=1e-5
    )
    assert metrics["adapt/final_test_total_mse"] != metrics["adapt/initial_test_total_mse"]


def test_random_init_needs_no_behavioural_cloning(make_cfg, tmp_path):
    result = run_task(make_cfg(*ADAPT, "task.init=random", "tracking.enabled=false"))
    assert result["adapt/total_episodes"] == ADAPT_EPISODES
    assert not (tmp_path / "state" / "bc").exists()


def test_an_adaptation_of_the_last_layer_leaves_the_others_as_they_started(make_cfg):
    cfg = make_cfg(*ADAPT, "task.init=random", "task.last_layers=1", "tracking.enabled=false")
    result = run_task(cfg)
    start = PolicyFamily(initial_policy(cfg))
    adapted = BehaviouralCloning.load_from_checkpoint(result["policy"], weights_only=True)
    last = start.layers()[-1]
    moved = {
        name: not torch.equal(p, dict(start.model.named_parameters())[name])
        for name, p in adapted.named_parameters()
    }
    assert moved == {name: name.startswith(f"{last}.") for name in moved}
    assert result["adapt/adapted_params"] == sum(
        p.numel() for name, p in adapted.named_parameters() if name.startswith(f"{last}.")
    )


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
    # The reference rollout runs on every backend (each worker drives its share in turn).
    validate(make_cfg(*ADAPT, "task.rollout=one_at_a_time", "evaluation.backend=process"))


def test_study_experiments_compose(make_cfg):
    cfg = make_cfg("+experiment=four_case")
    assert cfg.task.name == "adapt" and cfg.optimizer.noise.value == "laplace"
    assert cfg.task.perturbation.value == "layer_relative" and cfg.optimizer.step.value == "sgd"
    # The paper's raw Laplace(0, 0.07) on every weight, one override away.
    paper = make_cfg("+experiment=four_case", "optimizer=laplace", "task.perturbation=absolute")
    assert paper.optimizer.scale == 0.07 and paper.task.perturbation.value == "absolute"
    assert make_cfg("+experiment=adapt_settings").model.name == "large"


def test_a_calibrated_scale_moves_the_actions_by_the_share_asked_for(make_cfg):
    family = tiny_family()
    parameterisation = Parameterisation.of(family, Perturbation.layer_relative)
    frames = np.random.default_rng(0).integers(0, 256, (8, 66, 200, 3), dtype=np.uint8)
    found = {}
    for target in (1.0, 4.0):
        scale, measured = calibrated_scale(
            family, parameterisation, frames, Noise.laplace, target, start=0.1, seed=0
        )
        assert measured == pytest.approx(target, rel=0.1)
        found[target] = scale
    assert found[4.0] > 2 * found[1.0]
    # A function of the policy, the frames and the seed: a rerun finds the same scale.
    again = calibrated_scale(family, parameterisation, frames, Noise.laplace, 4.0, 0.1, seed=0)
    assert again[0] == found[4.0]
    # The measurement leaves the policy at its starting weights.
    assert np.array_equal(family.flat(), parameterisation.origin)
    with pytest.raises(ValueError, match=r"task\.action_change_pct=0\.0 is not allowed"):
        schema.validate(make_cfg(*ADAPT, "task.action_change_pct=0"))


def test_the_adapted_policys_gain_is_paired_episode_by_episode():
    """Both policies drive the same target test episodes: the gain is taken per episode, and
    an episode both drive alike counts as neither better nor worse."""
    from gfpas.report.claims import paired_gain_text
    from gfpas.tasks.adapt import paired_gain

    gain = paired_gain(
        np.array([50.0, 100.0, 80.0, 20.0]), np.array([60.0, 100.0, 70.0, 60.0]), "target"
    )
    se = np.std([10.0, 0.0, -10.0, 40.0], ddof=1) / 2
    assert gain == {
        "target_reward_gain_pct": pytest.approx(10.0),
        "target_reward_gain_se_pct": pytest.approx(se),
        "target_episodes_better": 2,
        "target_episodes_worse": 1,
    }
    metrics = {
        "adapt/initial_target_reward_pct": 62.5,
        "adapt/final_target_reward_pct": 72.5,
        **{f"adapt/{k}": v for k, v in gain.items()},
    }
    assert paired_gain_text(metrics) == f"+10.0 ± {se:.1f} points, 2 episodes better / 1 worse"
    # A run from before the paired gain was logged: the difference of the means alone.
    old = {
        k: metrics[k] for k in ("adapt/initial_target_reward_pct", "adapt/final_target_reward_pct")
    }
    assert paired_gain_text(old) == "+10.0 points"
