"""The two estimators on a linear objective F(θ) = gᵀθ, whose gradient g is known."""

from __future__ import annotations

import numpy as np
import pytest

from gfpas.es import Estimator, Noise
from gfpas.es import noise as noise_mod
from gfpas.es.estimators import centered_ranks, estimate_gradient, rank_utilities

G = np.linspace(-1.0, 2.0, 10)


def block_estimates(estimator, noise, scale, blocks, k, seed, g=G):
    """`blocks` independent estimates, each averaged over k antithetic directions."""
    rng = np.random.default_rng(seed)
    c = 0.5
    m2 = noise_mod.second_moment(noise, scale)
    out = np.empty((blocks, g.size))
    for b in range(blocks):
        deltas = noise_mod.sample(noise, scale, rng, (k, g.size))
        y_plus = (g @ (c * deltas.T.astype(np.float64))).ravel()
        y_minus = -y_plus
        out[b] = estimate_gradient(estimator, deltas, y_plus, y_minus, c, m2)
    return out


@pytest.mark.parametrize(
    ("estimator", "noise"),
    [
        (Estimator.es, Noise.laplace),
        (Estimator.es, Noise.gaussian),
        (Estimator.es, Noise.rademacher),
        (Estimator.spsa, Noise.rademacher),
    ],
)
def test_estimator_is_unbiased_on_a_linear_objective(estimator, noise):
    # 2,000 blocks of 50 directions = 10⁵ draws. Tolerance: every coordinate's mean within
    # 5 standard errors of g, and the whole mean within 5 % of |g| in norm.
    estimates = block_estimates(estimator, noise, 0.07, blocks=2000, k=50, seed=1)
    mean = estimates.mean(axis=0)
    stderr = estimates.std(axis=0, ddof=1) / np.sqrt(len(estimates))
    assert np.all(np.abs(mean - G) < 5 * stderr + 1e-9)
    assert np.linalg.norm(mean - G) < 0.05 * np.linalg.norm(G)


def _variance_growth(noise: Noise, seed: int) -> float:
    """Sample variance of coordinate 0 over all 10⁴ blocks divided by that over the first 100."""
    estimates = block_estimates(Estimator.spsa, noise, 0.07, blocks=10_000, k=10, seed=seed)[:, 0]
    return estimates.var(ddof=1) / estimates[:100].var(ddof=1)


@pytest.mark.parametrize("noise", [Noise.laplace, Noise.gaussian])
def test_spsa_with_continuous_noise_is_heavy_tailed(noise):
    # E[1/Δᵢ²] = ∞: the sample variance is dominated by the smallest |Δᵢ| drawn so far and keeps
    # growing with the number of draws (like the draw count itself), instead of settling.
    # Median over 9 streams of the variance ratio (10⁴ vs 10² blocks): about 100 is typical for
    # an infinite variance, 1 for a finite one.
    growth = np.median([_variance_growth(noise, seed) for seed in range(9)])
    assert growth > 5


def test_spsa_with_rademacher_noise_has_a_settled_variance():
    growth = np.median([_variance_growth(Noise.rademacher, seed) for seed in range(9)])
    assert 0.5 < growth < 2


def test_spsa_treats_an_exactly_zero_coordinate_as_contributing_nothing():
    deltas = np.array([[0.0, 1.0], [1.0, -1.0]], dtype=np.float32)
    g = estimate_gradient(
        Estimator.spsa, deltas, np.array([1.0, 2.0]), np.array([0.0, 0.0]), 0.5, 1.0
    )
    assert np.all(np.isfinite(g))
    np.testing.assert_allclose(g, [(0 + 2.0 / 1.0) / 2, (1.0 / 1.0 + 2.0 / -1.0) / 2])


@pytest.mark.parametrize("noise", list(Noise))
def test_noise_moments_match_second_moment(noise):
    scale = 0.07
    raw = noise_mod.sample(noise, scale, np.random.default_rng(0), (1000, 1000))
    assert raw.dtype == np.float32 and raw.shape == (1000, 1000)
    draws = raw.astype(np.float64)
    assert abs(draws.mean()) < 5 * scale / 1000
    np.testing.assert_allclose((draws**2).mean(), noise_mod.second_moment(noise, scale), rtol=0.01)


def test_laplace_draws_have_laplace_shape():
    b = 0.07
    draws = noise_mod.sample(Noise.laplace, b, np.random.default_rng(3), (1, 10**6)).ravel()
    # Laplace(0, b): E|Δ| = b and P(|Δ| > b·ln 10) = 0.1.
    np.testing.assert_allclose(np.abs(draws).mean(), b, rtol=0.01)
    np.testing.assert_allclose((np.abs(draws) > b * np.log(10)).mean(), 0.1, rtol=0.02)
    assert 0.49 < (draws > 0).mean() < 0.51


def test_rademacher_draws_are_plus_minus_scale():
    draws = noise_mod.sample(Noise.rademacher, 0.3, np.random.default_rng(0), (4, 1000))
    assert set(np.unique(draws).tolist()) == {np.float32(-0.3), np.float32(0.3)}


def test_centered_ranks_span_minus_half_to_half_in_order():
    ranks = centered_ranks(np.array([3.0, -1.0, 10.0, 0.0]))
    np.testing.assert_allclose(ranks, [1 / 6, -0.5, 0.5, -1 / 6])


def test_rank_utilities_weigh_only_the_order_and_sum_to_zero():
    # n = 4: raw weights log 3 − log i for the best two, 0 for the rest.
    utilities = rank_utilities(np.array([3.0, -1.0, 10.0, 0.0]))
    raw = np.array([np.log(3) - np.log(2), 0.0, np.log(3), 0.0])
    np.testing.assert_allclose(utilities, raw / raw.sum() - 0.25)
    assert utilities.sum() == pytest.approx(0.0, abs=1e-12)
    # Any penalty size gives the same weights: only the order counts.
    np.testing.assert_array_equal(utilities, rank_utilities(np.array([3.0, -80.0, 10.0, 0.0])))
    # Tied members share their mean utility, and the sum stays zero.
    tied = rank_utilities(np.array([5.0, 5.0, 1.0, 0.0]))
    assert tied[0] == tied[1] == pytest.approx((utilities[2] + utilities[0]) / 2)
    assert tied.sum() == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("n", [1, 2, 3, 16])
def test_rank_utilities_fall_with_rank_and_the_worse_half_push_alike(n):
    values = np.random.default_rng(n).permutation(n).astype(float).reshape(-1, 1)
    utilities = rank_utilities(values)
    assert utilities.shape == values.shape
    by_rank = utilities.ravel()[np.argsort(-values.ravel())]
    assert np.all(np.diff(by_rank) <= 0)
    assert by_rank.sum() == pytest.approx(0.0, abs=1e-12)
    if n >= 2:
        # Raw weights are positive above rank n/2 + 1, zero from there on: −1/n each.
        np.testing.assert_allclose(by_rank[(n + 1) // 2 :], -1.0 / n)
        assert by_rank[0] > 0
