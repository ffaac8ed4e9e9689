"""The search's reward (paper Eq. 5): R = R1 − λ(R1)·R2, λ(R1) = 0 if R1 < A else μ·(R1 − A).

R1 is the child's −(minimum validation total loss over its last 5 epochs), R2 its parameter
count. Below the loss threshold A only the loss counts; once a child reaches it, every
parameter costs μ·(R1 − A), so a bigger child wins only if its loss gain pays for its size.

Reading μ (the paper's "μ = 0.01/x"): adding x parameters to a child at R1 costs about
μ·x·(R1 − A) = 0.01·(R1 − A), i.e. the new layer must raise R1 by 1 % of its margin over A.
The paper's small-network search also never exceeds 252,241 parameters: `param_budget` makes
that a hard limit. Children over it, or whose feature map collapses, are not trained; their
reward is a recorded penalty, lower than any trained child's.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class RewardConfig:
    name: str = "paper"
    # The threshold on R1 = −loss (so A = −0.05 means "validation loss 0.05 or less").
    A: float = -0.05
    mu: float = 2.0e-7
    # Hard limit on R2; null for none.
    param_budget: int | None = None
    # Reward of an over-budget child: −budget_penalty·(1 + R2 / param_budget), graded so that
    # the optimizer is pushed toward smaller children.
    budget_penalty: float = 1.0
    # Reward of a child whose feature map collapses on the input.
    collapse_penalty: float = 3.0

    def __post_init__(self) -> None:
        if self.mu < 0:
            raise ValueError(f"reward.mu={self.mu!r} is not allowed: must be >= 0")
        if self.param_budget is not None and self.param_budget < 1:
            raise ValueError(
                f"reward.param_budget={self.param_budget!r} is not allowed: give an integer >= 1 "
                "or null for no budget"
            )
        for key in ("budget_penalty", "collapse_penalty"):
            if getattr(self, key) <= 0:
                raise ValueError(f"reward.{key}={getattr(self, key)!r} is not allowed: must be > 0")


def lagrange(cfg: RewardConfig, r1: float) -> float:
    return 0.0 if r1 < cfg.A else cfg.mu * (r1 - cfg.A)


def reward(cfg: RewardConfig, r1: float, r2: int) -> float:
    return r1 - lagrange(cfg, r1) * r2


def over_budget(cfg: RewardConfig, r2: int) -> bool:
    return cfg.param_budget is not None and r2 > cfg.param_budget


def budget_penalty(cfg: RewardConfig, r2: int) -> float:
    return -cfg.budget_penalty * (1.0 + r2 / cfg.param_budget)


def collapse_penalty(cfg: RewardConfig) -> float:
    return -cfg.collapse_penalty
