"""Update rules that ascend a gradient estimate (objectives are rewards: maximised)."""

from __future__ import annotations

import numpy as np

from gfpas.es.config import OptimizerConfig, StepRule


def apply_update(
    cfg: OptimizerConfig,
    theta: np.ndarray,
    gradient: np.ndarray,
    lr: float,
    adam_m: np.ndarray | None,
    adam_v: np.ndarray | None,
    adam_t: int,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """One ascent step; returns new (theta, adam_m, adam_v) without touching the inputs."""
    if cfg.step is StepRule.sgd:
        direction = gradient
    else:
        b1, b2 = cfg.adam_beta1, cfg.adam_beta2
        adam_m = np.float32(b1) * adam_m + np.float32(1 - b1) * gradient
        adam_v = np.float32(b2) * adam_v + np.float32(1 - b2) * np.square(gradient)
        m_hat_scale = 1.0 / (1 - b1**adam_t)
        v_hat_scale = 1.0 / (1 - b2**adam_t)
        direction = (adam_m * np.float32(m_hat_scale)) / (
            np.sqrt(adam_v * np.float32(v_hat_scale)) + np.float32(cfg.adam_eps)
        )
    new_theta = theta + np.float32(lr) * direction
    if cfg.weight_decay:
        # Decoupled decay (AdamW style), so the decay strength does not depend on the estimate.
        new_theta -= np.float32(lr * cfg.weight_decay) * theta
    return new_theta.astype(np.float32, copy=False), adam_m, adam_v
