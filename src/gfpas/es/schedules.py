"""Spall's gain sequences for the step size and the perturbation size."""

from __future__ import annotations

from gfpas.es.config import OptimizerConfig


def step_size(cfg: OptimizerConfig, k: int) -> float:
    """a_k = a / (k + 1 + A)^alpha."""
    return cfg.a / (k + 1 + cfg.A) ** cfg.alpha


def perturbation_size(cfg: OptimizerConfig, k: int) -> float:
    """c_k = c / (k + 1)^gamma."""
    return cfg.c / (k + 1) ** cfg.gamma
