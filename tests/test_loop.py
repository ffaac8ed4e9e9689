"""The one ES loop (es/loop.py): the order it calls its hooks in, what stops it, what its
checkpoint keeps, and a resume that gives the uninterrupted run's iterates and hook state."""

from __future__ import annotations

import numpy as np
import pytest

from gfpas.es import Checkpointer, GradientFreeOptimizer, OptimizerConfig, objectives
from gfpas.es.loop import FINISHED, Evaluated, Hooks, run


class Recording(Hooks):
    """Counts its steps in the checkpoint, stops after `stop_after` updates, and writes down
    every call the loop makes."""

    def __init__(self, stop_after: int | None = None, kill_at: int | None = None) -> None:
        self.calls: list[str] = []
        self.steps = 0
        self.stop_after = stop_after
        self.kill_at = kill_at

    def restore(self, state):
        self.calls.append("restore")
        self.steps = state.extra.get("steps", 0)

    def extra(self):
        return {"steps": self.steps}

    def before_step(self, state):
        self.calls.append(f"before_step {state.iteration}")
        return state, False

    def after_step(self, state, info, evaluated, previous):
        self.calls.append(f"after_step {info.iteration}")
        assert evaluated.payload == "payload"
        assert not np.array_equal(previous, state.theta)
        self.steps += 1
        if self.kill_at is not None and state.iteration == self.kill_at:
            raise KeyboardInterrupt
        return self.stop_after is not None and self.steps >= self.stop_after

    def on_stop(self, state):
        self.calls.append(f"on_stop {state.iteration}")


def sphere(state, population):
    values = [-objectives.sphere(population.candidate(j)) for j in range(len(population))]
    return Evaluated(np.array(values), "payload")


def optimizer() -> GradientFreeOptimizer:
    return GradientFreeOptimizer(OptimizerConfig(population=2, a=0.05))


def test_the_loop_calls_its_hooks_in_order_and_stops_at_the_iteration_budget(tmp_path):
    hooks = Recording()
    state = run(optimizer(), sphere, np.ones(4), 0, hooks, iterations=2)
    assert hooks.calls == [
        "restore",
        "before_step 0",
        "after_step 0",
        "before_step 1",
        "after_step 1",
        "before_step 2",
        "on_stop 2",
    ]
    assert state.iteration == 2 and state.extra == {"steps": 2, FINISHED: True}


def test_a_hook_stops_the_loop_and_the_finished_run_is_not_run_again(tmp_path):
    checkpointer = Checkpointer(tmp_path)
    state = run(optimizer(), sphere, np.ones(4), 0, Recording(stop_after=3), 10, checkpointer)
    assert state.iteration == 3 and checkpointer.load().extra[FINISHED]
    again = Recording()
    resumed = run(optimizer(), sphere, np.ones(4), 0, again, 10, checkpointer)
    assert again.calls == ["restore"] and again.steps == 3
    assert np.array_equal(resumed.theta, state.theta)


def test_an_evaluation_that_finds_its_budget_spent_stops_without_a_step(tmp_path):
    calls = []

    def budgeted(state, population):
        calls.append(state.iteration)
        return None if len(calls) == 3 else sphere(state, population)

    checkpointer = Checkpointer(tmp_path)
    hooks = Recording()
    state = run(optimizer(), budgeted, np.ones(4), 0, hooks, 10, checkpointer)
    # Two updates; the third population was asked for (its draws are spent) but not told.
    assert state.iteration == 2 and hooks.calls[-1] == "on_stop 2"
    assert checkpointer.load().extra == {"steps": 2, FINISHED: True}


def test_a_killed_run_resumes_to_the_uninterrupted_iterates_and_hook_state(tmp_path):
    whole = run(optimizer(), sphere, np.ones(4), 0, Recording(), 6)
    checkpointer = Checkpointer(tmp_path, every=2)
    with pytest.raises(KeyboardInterrupt):
        run(optimizer(), sphere, np.ones(4), 0, Recording(kill_at=5), 6, checkpointer)
    assert checkpointer.load().iteration == 4 and checkpointer.load().extra == {"steps": 4}
    resumed_hooks = Recording()
    resumed = run(optimizer(), sphere, np.ones(4), 0, resumed_hooks, 6, checkpointer)
    assert resumed_hooks.calls[:2] == ["restore", "before_step 4"]
    assert np.array_equal(resumed.theta, whole.theta)
    assert resumed.rng_state == whole.rng_state
    assert resumed.extra == whole.extra == {"steps": 6, FINISHED: True}
