"""Standard test objectives, written as rewards (maximised): F(θ) = −f(θ)."""

from __future__ import annotations

import functools
import time
from collections.abc import Callable

import numpy as np

OBJECTIVES = ("sphere", "rosenbrock", "noisy_quadratic")


def sphere(theta: np.ndarray, seed: int = 0) -> float:
    x = theta.astype(np.float64, copy=False)
    return -float(x @ x)


def rosenbrock(theta: np.ndarray, seed: int = 0) -> float:
    x = theta.astype(np.float64, copy=False)
    return -float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


def noisy_quadratic(theta: np.ndarray, seed: int = 0, noise_std: float = 0.1) -> float:
    """An ill-conditioned quadratic (curvatures 1..10) plus Gaussian noise drawn from `seed`.

    Under common random numbers both members of a pair see the same noise, which cancels in
    y⁺ − y⁻.
    """
    x = theta.astype(np.float64, copy=False)
    curvature = np.linspace(1.0, 10.0, x.size)
    noise = np.random.default_rng(seed).standard_normal() * noise_std
    return -float(curvature @ (x * x)) + noise


def start_point(name: str, dim: int) -> np.ndarray:
    """Where each objective's runs start: away from the optimum, the same for every noise."""
    if name == "rosenbrock":
        return np.zeros(dim, dtype=np.float32)
    return np.ones(dim, dtype=np.float32)


def get(name: str, noise_free: bool = False) -> Callable[[np.ndarray, int], float]:
    """The objective called `name`; `noise_free` drops evaluation noise (to track progress)."""
    if name not in OBJECTIVES:
        raise ValueError(f"task.objective={name!r} is not allowed: choose one of {OBJECTIVES}")
    if name == "noisy_quadratic":
        return functools.partial(noisy_quadratic, noise_std=0.0) if noise_free else noisy_quadratic
    return {"sphere": sphere, "rosenbrock": rosenbrock}[name]


def slow_sphere(theta: np.ndarray, seed: int = 0, seconds: float = 0.05) -> float:
    """The sphere plus a busy wait: an objective whose cost dominates, for backend benchmarks."""
    deadline = time.perf_counter() + seconds
    while time.perf_counter() < deadline:
        pass
    return sphere(theta, seed)
