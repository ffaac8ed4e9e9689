"""The ask/tell engine on plain functions: convergence, validation, update rules."""

from __future__ import annotations

import numpy as np
import pytest

from gfpas.es import GradientFreeOptimizer, OptimizerConfig, SerialBackend, objectives, optimize


def run(cfg: OptimizerConfig, objective=objectives.sphere, dim=10, iterations=300, seed=0):
    return optimize(
        GradientFreeOptimizer(cfg),
        objective,
        np.ones(dim, np.float32),
        iterations,
        seed,
        SerialBackend(),
        progress_every_s=1e9,
    )


@pytest.mark.parametrize(
    ("noise", "scale", "estimator"),
    [
        ("laplace", 0.07, "es"),
        ("gaussian", 0.1, "es"),
        ("rademacher", 0.1, "es"),
        ("rademacher", 0.1, "spsa"),
    ],
)
@pytest.mark.parametrize("step", ["sgd", "adam"])
def test_converges_on_a_quadratic(noise, scale, estimator, step):
    cfg = OptimizerConfig(noise=noise, scale=scale, estimator=estimator, step=step, a=0.05)
    initial = objectives.sphere(np.ones(10, np.float32))
    final = run(cfg)
    assert objectives.sphere(final.theta) > initial * 1e-3  # f(θ) fell by 1000x (values are −f)
    assert final.iteration == 300
    assert final.evaluations == 300 * 2 * cfg.population


def test_converges_on_a_noisy_quadratic_with_rank_shaping():
    cfg = OptimizerConfig(fitness_shaping="centered_rank", step="adam", a=0.05)
    final = run(cfg, objective=objectives.noisy_quadratic, iterations=300)
    assert objectives.get("noisy_quadratic", noise_free=True)(final.theta, 0) > -0.5  # from -55


def test_common_random_numbers_share_a_seed_within_each_pair():
    opt = GradientFreeOptimizer(OptimizerConfig(population=4))
    population, _ = opt.ask(opt.init(np.zeros(3), seed=0))
    assert np.array_equal(population.seeds[0::2], population.seeds[1::2])
    assert len(set(population.seeds[0::2].tolist())) == 4
    independent = GradientFreeOptimizer(OptimizerConfig(population=4, common_random_numbers=False))
    population, _ = independent.ask(independent.init(np.zeros(3), seed=0))
    assert len(set(population.seeds.tolist())) == 8


def test_candidates_are_antithetic_pairs():
    opt = GradientFreeOptimizer(OptimizerConfig(population=3, c=0.5))
    population, _ = opt.ask(opt.init(np.arange(5.0), seed=0))
    for i in range(3):
        plus, minus = population.candidate(2 * i), population.candidate(2 * i + 1)
        np.testing.assert_allclose((plus + minus) / 2, np.arange(5.0), atol=1e-6)
        np.testing.assert_allclose(plus - minus, 2 * 0.5 * population.deltas[i], atol=1e-6)


def test_gain_sequences_follow_spall():
    cfg = OptimizerConfig(step="sgd", a=0.2, A=10, alpha=0.602, c=0.3, gamma=0.101)
    opt = GradientFreeOptimizer(cfg)
    state = opt.init(np.ones(4), seed=0)
    for k in range(3):
        population, state = opt.ask(state)
        state, info = opt.tell(state, population, np.zeros(len(population)))
        assert info.step_size == pytest.approx(0.2 / (k + 1 + 10) ** 0.602)
        assert info.perturbation_size == pytest.approx(0.3 / (k + 1) ** 0.101)


def test_weight_decay_shrinks_theta_when_the_objective_is_flat():
    opt = GradientFreeOptimizer(OptimizerConfig(step="sgd", a=0.1, weight_decay=0.5))
    state = opt.init(np.ones(4), seed=0)
    population, state = opt.ask(state)
    state, _ = opt.tell(state, population, np.ones(len(population)))
    np.testing.assert_allclose(state.theta, 1 - 0.1 * 0.5)


def test_tell_rejects_wrong_shapes_and_non_finite_values():
    opt = GradientFreeOptimizer(OptimizerConfig(population=2))
    state = opt.init(np.ones(3), seed=0)
    population, state = opt.ask(state)
    with pytest.raises(ValueError, match=r"expected shape \(4,\)"):
        opt.tell(state, population, np.zeros(3))
    with pytest.raises(ValueError, match=r"non-finite values for members \[1\]"):
        opt.tell(state, population, np.array([0.0, np.nan, 0.0, 0.0]))


def test_an_update_that_overflows_is_refused():
    opt = GradientFreeOptimizer(OptimizerConfig(step="sgd", a=1e39))
    state = opt.init(np.ones(3), seed=0)
    population, state = opt.ask(state)
    with pytest.raises(FloatingPointError, match="iteration 0: the update made parameters"):
        opt.tell(state, population, np.arange(len(population), dtype=float))


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("scale", -0.1, "optimizer.scale=-0.1 is not allowed"),
        ("population", 0, "optimizer.population=0 is not allowed"),
        ("noise", "cauchy", "'cauchy' is not a valid Noise"),
        ("alpha", 2.0, "optimizer.alpha=2.0 is not allowed: alpha must be in"),
    ],
)
def test_config_rejects_bad_values(key, value, message):
    with pytest.raises(ValueError, match=message):
        OptimizerConfig(**{key: value})
