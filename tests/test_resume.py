"""A run killed mid-way and resumed produces the same iterates, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from gfpas.es import (
    Checkpointer,
    GradientFreeOptimizer,
    OptimizerConfig,
    SerialBackend,
    objectives,
    optimize,
)


class Killed(Exception):
    pass


def _run(cfg, iterations, checkpointer=None, kill_at=None):
    def on_step(state, info):
        if kill_at is not None and state.iteration == kill_at:
            raise Killed

    return optimize(
        GradientFreeOptimizer(cfg),
        objectives.noisy_quadratic,
        np.ones(50, np.float32),
        iterations,
        seed=7,
        backend=SerialBackend(),
        checkpointer=checkpointer,
        on_step=on_step,
        progress_every_s=1e9,
    )


@pytest.mark.parametrize("step", ["adam", "sgd"])
def test_resume_after_a_kill_gives_bitwise_equal_iterates(tmp_path, step):
    cfg = OptimizerConfig(step=step, a=0.01, fitness_shaping="centered_rank")
    uninterrupted = _run(cfg, 30)
    checkpointer = Checkpointer(tmp_path, every=4)
    with pytest.raises(Killed):
        _run(cfg, 30, checkpointer, kill_at=18)
    assert checkpointer.load().iteration == 16
    resumed = _run(cfg, 30, checkpointer)
    assert resumed.iteration == 30
    assert np.array_equal(resumed.theta, uninterrupted.theta)
    assert resumed.rng_state == uninterrupted.rng_state
    assert resumed.best_value == uninterrupted.best_value
    assert resumed.evaluations == uninterrupted.evaluations
    if step == "adam":
        assert np.array_equal(resumed.adam_m, uninterrupted.adam_m)
        assert np.array_equal(resumed.adam_v, uninterrupted.adam_v)


def test_a_completed_run_is_not_run_again(tmp_path):
    cfg = OptimizerConfig()
    checkpointer = Checkpointer(tmp_path, every=5)
    done = _run(cfg, 10, checkpointer)
    again = _run(cfg, 10, checkpointer, kill_at=11)  # would raise if it stepped again
    assert again.iteration == 10 and np.array_equal(again.theta, done.theta)


def test_checkpoint_of_another_size_is_refused(tmp_path):
    checkpointer = Checkpointer(tmp_path, every=1)
    _run(OptimizerConfig(), 2, checkpointer)
    with pytest.raises(ValueError, match="holds 50 parameters but this run has 3"):
        optimize(
            GradientFreeOptimizer(OptimizerConfig()),
            objectives.sphere,
            np.ones(3),
            5,
            0,
            SerialBackend(),
            checkpointer=checkpointer,
        )
