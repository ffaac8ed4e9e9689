"""Gradient estimates from antithetic pairs of measurements.

For linear F(θ) = gᵀθ and Δ with independent zero-mean coordinates:

* `es`:   (y⁺ − y⁻)/(2c) · Δ / E[Δᵢ²] = (gᵀΔ) Δ / E[Δᵢ²], whose mean is g for every noise.
* `spsa`: (y⁺ − y⁻)/(2c·Δᵢ) = gᵢ + Σ_{j≠i} gⱼ Δⱼ/Δᵢ. With Rademacher Δ, 1/Δᵢ = Δᵢ and the
  estimate is unbiased (Spall's SPSA). With Gaussian or Laplace Δ, E[1/Δᵢ²] is infinite: the
  cross terms have no finite variance (nor, strictly, a mean), so averages of the estimate do
  not settle as more draws are taken. See docs/estimators.md.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gfpas.es.config import Estimator, FitnessShaping


def centered_ranks(values: np.ndarray) -> np.ndarray:
    """Ranks of `values` mapped linearly onto [-0.5, 0.5] (Salimans et al. 2017). Equal values
    share the mean of their ranks: members that scored the same (in architecture search, often
    the same child) must pull the update neither way."""
    flat = values.ravel()
    ranks = np.empty(flat.size, dtype=np.float64)
    order = np.argsort(flat, kind="stable")
    ranks[order] = np.arange(flat.size, dtype=np.float64)
    ranks = _shared_by_ties(flat, ranks)
    if flat.size > 1:
        ranks = ranks / (flat.size - 1) - 0.5
    else:
        ranks[:] = 0.0
    return ranks.reshape(values.shape)


def rank_utilities(values: np.ndarray) -> np.ndarray:
    """NES's rank utilities (Wierstra et al. 2014): the i-th best of n members weighs
    max(0, log(n/2 + 1) − log i), normalised to sum to 1, minus 1/n. Only the better half
    has a raw weight; after the 1/n is taken off, about the best third pull the update
    toward themselves (5 of 16), and the worse half all push alike with −1/n. Equal values
    share the mean of their utilities, as with centred ranks."""
    flat = values.ravel()
    n = flat.size
    if n == 0:  # no members: nothing to weigh (np.unique's counts would be empty)
        return np.zeros(values.shape, dtype=np.float64)
    raw = np.maximum(0.0, np.log(n / 2 + 1) - np.log(np.arange(1, n + 1, dtype=np.float64)))
    by_rank = raw / raw.sum() - 1.0 / n
    utilities = np.empty(n, dtype=np.float64)
    utilities[np.argsort(-flat, kind="stable")] = by_rank
    return _shared_by_ties(flat, utilities).reshape(values.shape)


def _shared_by_ties(flat: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """`weights` with each group of equal `flat` values given the group's mean weight, so
    members that scored the same (often the same child) pull the update neither way."""
    _, group, counts = np.unique(flat, return_inverse=True, return_counts=True)
    if counts.max() > 1:
        return (np.bincount(group, weights=weights) / counts)[group]
    return weights


def shape_fitness(values: np.ndarray, shaping: FitnessShaping) -> np.ndarray:
    if shaping is FitnessShaping.centered_rank:
        return centered_ranks(values)
    if shaping is FitnessShaping.utility:
        return rank_utilities(values)
    return np.asarray(values, dtype=np.float64)


def _weighted_sum(weights: np.ndarray, rows: Sequence[np.ndarray]) -> np.ndarray:
    """Σ weights[i]·rows[i]: one matrix product for an array, in place for a list of views."""
    if isinstance(rows, np.ndarray):
        return weights @ rows
    total = np.zeros(rows[0].shape, dtype=np.float32)
    scratch = np.empty_like(total)
    for weight, row in zip(weights, rows, strict=True):
        np.multiply(row, weight, out=scratch)
        total += scratch
    return total


def estimate_gradient(
    estimator: Estimator,
    deltas: Sequence[np.ndarray],
    y_plus: np.ndarray,
    y_minus: np.ndarray,
    c: float,
    delta_second_moment: float,
) -> np.ndarray:
    """Average over the K directions (rows of `deltas`: a (K, n) array, or K slices of a noise
    table) of the chosen per-direction estimate."""
    k = len(deltas)
    slopes = (np.asarray(y_plus, np.float64) - np.asarray(y_minus, np.float64)) / (2.0 * c)
    if estimator is Estimator.es:
        weights = (slopes / (k * delta_second_moment)).astype(np.float32)
        return _weighted_sum(weights, deltas)
    if estimator is Estimator.spsa:
        # Eq. 4 divides by Δᵢ. A coordinate drawn as exactly 0 (float32 draws do hit it, about
        # once in 10⁷) would give inf; Eq. 4 is undefined there, and it contributes nothing.
        rows = np.asarray(deltas)
        inverse = np.divide(np.float32(1.0), rows, out=np.zeros_like(rows), where=rows != 0)
        return (slopes / k).astype(np.float32) @ inverse
    raise ValueError(f"unknown estimator {estimator!r}")  # pragma: no cover
