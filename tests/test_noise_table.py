"""The shared noise table: directions as offsets into one seeded table (Salimans et al. 2017)."""

from __future__ import annotations

import numpy as np
import pytest

from gfpas.es import GradientFreeOptimizer, OptimizerConfig, objectives
from gfpas.es.noise import NoiseTable, second_moment


def test_directions_are_slices_of_the_table_at_the_drawn_offsets():
    cfg = OptimizerConfig(population=3, c=0.5, noise_table_size=1000, noise_table_seed=7)
    opt = GradientFreeOptimizer(cfg)
    state = opt.init(np.arange(5.0), seed=0)
    population, next_state = opt.ask(state)
    table = NoiseTable(cfg.noise, cfg.scale, 1000, seed=7)  # another process's copy
    assert population.offsets is not None and len(population.offsets) == 3
    for i, offset in enumerate(population.offsets):
        direction = table.values[offset : offset + 5]
        np.testing.assert_array_equal(population.deltas[i], direction)
        # A worker holding the table forms the candidate from centre, offset and sign alone.
        np.testing.assert_array_equal(
            population.candidate(2 * i),
            np.arange(5.0, dtype=np.float32) + np.float32(0.5) * direction,
        )
    # The offsets come from the optimizer's state: the same state asks the same population.
    again, _ = opt.ask(state)
    np.testing.assert_array_equal(again.offsets, population.offsets)
    assert not np.array_equal(opt.ask(next_state)[0].offsets, population.offsets)


def test_the_table_holds_the_configured_noise():
    table = NoiseTable(OptimizerConfig().noise, 0.07, 200_000, seed=1)
    assert table.values.dtype == np.float32 and not table.values.flags.writeable
    assert np.mean(table.values**2) == pytest.approx(
        second_moment(OptimizerConfig().noise, 0.07), rel=0.02
    )


@pytest.mark.parametrize("table_size", [0, 50_000])
def test_on_a_linear_objective_the_estimate_averages_to_the_gradient(table_size):
    """Same estimator statistics with and without the table: the mean of the es estimate of
    F(θ) = gᵀθ is g, and its spread per coordinate matches fresh draws'."""
    g = np.linspace(-1.0, 1.0, 20)
    cfg = OptimizerConfig(population=4, c=0.1, noise_table_size=table_size, step="sgd", a=1e-9)
    opt = GradientFreeOptimizer(cfg)
    state = opt.init(np.zeros(g.size), seed=3)
    estimates = []
    for _ in range(1500):
        population, state = opt.ask(state)
        values = np.array([g @ population.candidate(j) for j in range(len(population))])
        state, info = opt.tell(state, population, values)
        # With SGD the move is a·estimate: recover the estimate from the step taken.
        estimates.append((state.theta.astype(np.float64) - population.center) / info.step_size)
    mean = np.mean(estimates, axis=0)
    spread = np.std(estimates, axis=0)
    standard_error = spread / np.sqrt(len(estimates))
    assert np.all(np.abs(mean - g) < 4 * standard_error + 1e-3)
    # The sd of coordinate i over K Laplace directions, for independent coordinates:
    # sqrt((g_i²(m4/m2² − 1) + Σ_{j≠i} g_j²) / K); overlapping slices must not change it.
    k, m2, m4 = 4, 2 * 0.07**2, 24 * 0.07**4
    expected = np.sqrt(((m4 / m2**2 - 1) * g**2 + (np.sum(g**2) - g**2)) / k)
    np.testing.assert_allclose(spread, expected, rtol=0.15)


def test_a_table_smaller_than_the_dimension_is_refused_naming_the_key():
    opt = GradientFreeOptimizer(OptimizerConfig(noise_table_size=10))
    with pytest.raises(ValueError, match=r"optimizer\.noise_table_size=10 .* 20 parameters"):
        opt.ask(opt.init(np.zeros(20), seed=0))
    with pytest.raises(ValueError, match=r"optimizer\.noise_table_size=-1"):
        OptimizerConfig(noise_table_size=-1)


def test_the_optimizer_still_converges_with_the_table():
    cfg = OptimizerConfig(step="adam", a=0.05, noise_table_size=10_000)
    opt = GradientFreeOptimizer(cfg)
    state = opt.init(np.ones(10), seed=0)
    for _ in range(300):
        population, state = opt.ask(state)
        values = np.array(
            [objectives.sphere(population.candidate(j)) for j in range(len(population))]
        )
        state, _ = opt.tell(state, population, values)
    assert objectives.sphere(state.theta) > objectives.sphere(np.ones(10, np.float32)) * 1e-3
