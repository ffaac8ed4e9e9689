"""The schema of every `task/` config: one dataclass per task, with its range checks.

They live here, not beside each task's `run`, because the config schema
(:mod:`gfpas.schema`) needs all of them on every start, `--help` and task=describe included,
while the task modules import torch, Lightning, MLflow and highway-env. This module and what
it imports load none of those, so starting stays fast; a task's module is imported only when
that task runs (:func:`gfpas.tasks.run_task`).

A check names its key as the task's own config would spell it (`task.epochs`); where a
config is nested in another task's (bc's under `task.bc` of task=adapt),
:func:`gfpas.schema.validate` names the key where it sits.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from enum import Enum

from omegaconf import MISSING

from gfpas.adapt.config import ConvergenceConfig, Perturbation, SafeguardConfig
from gfpas.driving.domains import DomainConfig
from gfpas.driving.noise_injection import ActionNoiseConfig
from gfpas.models.augment import AugmentConfig
from gfpas.models.balance import BalanceConfig
from gfpas.search.config import (
    ChildTrainingConfig,
    ControllerConfig,
    EvolutionConfig,
    HalvingConfig,
    LocalityConfig,
)

# A name from the config that becomes a path (a file, a directory, an experiment's artifact
# folder): one plain component, never a way out of where it is put (`/`, `..`, a leading dot).
PLAIN_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


# The paper's three networks: PilotNet (Bojarski et al.) and its small and large searched ones,
# the names the report's tables give their rows.
PAPER_NETWORKS = ("bojarski", "small", "large")


def check_paper_network(key: str, value: str | None) -> None:
    """Raise ValueError naming `key` unless `value` is one of PAPER_NETWORKS or None."""
    if value is not None and value not in PAPER_NETWORKS:
        raise ValueError(
            f"{key}={value!r} is not allowed: one of {', '.join(PAPER_NETWORKS)}, or null"
        )


def check_plain_name(key: str, value: str) -> None:
    """Raise ValueError naming `key` unless `value` is a plain name (:data:`PLAIN_NAME`)."""
    if not PLAIN_NAME.fullmatch(value) or ".." in value:
        raise ValueError(
            f"{key}={value!r} is not allowed: it names a file or directory, so it must be a "
            "plain name: letters, digits, '_', '.' and '-', starting with a letter or digit, "
            "without '..'"
        )


class BenchObjective(str, Enum):
    sphere = "sphere"
    rosenbrock = "rosenbrock"
    noisy_quadratic = "noisy_quadratic"


@dataclass
class EsBenchTaskConfig:
    name: str = "es_bench"
    objective: BenchObjective = BenchObjective.sphere
    dim: int = "${preset.es_dim}"  # type: ignore[assignment]
    iterations: int = "${preset.es_iterations}"  # type: ignore[assignment]
    checkpoint_every: int = 10

    def __post_init__(self) -> None:
        self.objective = BenchObjective(self.objective)
        for key in ("dim", "iterations", "checkpoint_every"):
            if getattr(self, key) < 1:
                raise ValueError(f"task.{key}={getattr(self, key)!r} is not allowed: must be >= 1")


@dataclass
class CollectTaskConfig:
    name: str = "collect"
    source: DomainConfig = field(default_factory=DomainConfig)
    target: DomainConfig = field(default_factory=DomainConfig)
    train_episodes: int = "${preset.collect_train_episodes}"  # type: ignore[assignment]
    val_episodes: int = "${preset.collect_val_episodes}"  # type: ignore[assignment]
    test_episodes: int = "${preset.collect_test_episodes}"  # type: ignore[assignment]
    episode_s: float = "${preset.collect_episode_s}"  # type: ignore[assignment]
    episodes_per_shard: int = 4
    workers: int = 2
    grid_samples: int = 4
    # Noise injected into the executed action of train/val episodes; labels stay clean.
    noise: ActionNoiseConfig = field(default_factory=ActionNoiseConfig)

    def __post_init__(self) -> None:
        for key in ("train_episodes", "val_episodes", "test_episodes"):
            if getattr(self, key) < 0:
                raise ValueError(f"task.{key}={getattr(self, key)!r} is not allowed: must be >= 0")
        for key in ("episodes_per_shard", "workers"):
            if getattr(self, key) < 1:
                raise ValueError(f"task.{key}={getattr(self, key)!r} is not allowed: must be >= 1")
        if self.episode_s <= 0:
            raise ValueError(f"task.episode_s={self.episode_s!r} is not allowed: must be > 0")


@dataclass
class ExpertEvalTaskConfig:
    name: str = "expert_eval"
    episodes: int = "${preset.expert_eval_episodes}"  # type: ignore[assignment]
    workers: int = 2
    # The bar the issue sets: crash-free episodes and lane-violation events per km.
    min_crash_free_pct: float = 95.0
    max_lane_violations_per_km: float = 2.0

    def __post_init__(self) -> None:
        for key in ("episodes", "workers"):
            if getattr(self, key) < 1:
                raise ValueError(f"task.{key}={getattr(self, key)!r} is not allowed: must be >= 1")


@dataclass
class DescribeTaskConfig:
    name: str = "describe"


@dataclass
class DaggerConfig:
    """`task.dagger` of task=bc: rounds after the first training (0: none)."""

    rounds: int = 0
    # Source-domain episodes the policy drives per round, relabelled by the expert.
    episodes: int = 8
    # Further epochs of training on demonstrations + relabelled frames after each round.
    epochs: int = 2

    def __post_init__(self) -> None:
        for key, low in (("rounds", 0), ("episodes", 1), ("epochs", 1)):
            if getattr(self, key) < low:
                raise ValueError(
                    f"task.dagger.{key}={getattr(self, key)!r} is not allowed: must be >= {low}"
                )


class LrSchedule(str, Enum):
    constant = "constant"
    cosine = "cosine"


@dataclass
class BcTaskConfig:
    name: str = "bc"
    data: CollectTaskConfig = MISSING  # the collect config of the demonstrations it learns from
    epochs: int = "${preset.bc_epochs}"  # type: ignore[assignment]
    batch_size: int = 64
    lr: float = 1.0e-3
    # constant: Adam at `lr` throughout (the paper's); cosine: decayed to 0 over all epochs.
    lr_schedule: LrSchedule = LrSchedule.constant
    num_workers: int = 0
    # Closed-loop check after training: episodes driven by the network in `domain`.
    eval_episodes: int = "${preset.bc_eval_episodes}"  # type: ignore[assignment]
    # Optional DAgger rounds after the first `epochs` (off by default).
    dagger: DaggerConfig = field(default_factory=DaggerConfig)
    # Oversampling of a rare action (hard braking) in training.
    balance: BalanceConfig = field(default_factory=BalanceConfig)
    # Photometric augmentation of training frames (off: the frames as collected).
    augment: AugmentConfig = field(default_factory=AugmentConfig)

    def __post_init__(self) -> None:
        for key in ("epochs", "batch_size"):
            if getattr(self, key) < 1:
                raise ValueError(f"task.{key}={getattr(self, key)!r} is not allowed: must be >= 1")
        if self.lr <= 0:
            raise ValueError(f"task.lr={self.lr!r} is not allowed: must be > 0")
        for key in ("num_workers", "eval_episodes"):
            if getattr(self, key) < 0:
                raise ValueError(f"task.{key}={getattr(self, key)!r} is not allowed: must be >= 0")


# GIF frame delays are in hundredths of a second.
MAX_GIF_FPS = 50


@dataclass
class EvaluateTaskConfig:
    name: str = "evaluate"
    # The behavioural cloning whose checkpoint is evaluated when `policy` is null.
    bc: BcTaskConfig = MISSING
    # A policy logged to MLflow (runs:/<run id>/policy, models:/<name>/<version>), or a
    # BehaviouralCloning checkpoint: relative paths are looked up from the working directory,
    # then from paths.root_dir. Null: bc's checkpoint of `model`.
    policy: str | None = None
    episodes: int = "${preset.evaluate_episodes}"  # type: ignore[assignment]
    # How many of the episodes (the first ones) to record as GIFs; 0 records none.
    gif_episodes: int = 1
    gif_fps: int = 5

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError(f"task.episodes={self.episodes!r} is not allowed: must be >= 1")
        if not 0 <= self.gif_episodes <= self.episodes:
            raise ValueError(
                f"task.gif_episodes={self.gif_episodes!r} is not allowed: must be >= 0 and <= "
                f"task.episodes ({self.episodes})"
            )
        if not 1 <= self.gif_fps <= MAX_GIF_FPS:
            raise ValueError(
                f"task.gif_fps={self.gif_fps!r} is not allowed: must be in [1, {MAX_GIF_FPS}]"
            )


class Strategy(str, Enum):
    es = "es"
    random = "random"
    evolution = "evolution"

    def __str__(self) -> str:  # so `${task.strategy}` interpolates as "es", not "Strategy.es"
        return self.value


@dataclass
class SearchTaskConfig:
    name: str = "search"
    data: CollectTaskConfig = MISSING
    strategy: Strategy = Strategy.es
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    locality: LocalityConfig = field(default_factory=LocalityConfig)
    evolution: EvolutionConfig = field(default_factory=EvolutionConfig)
    child: ChildTrainingConfig = field(default_factory=ChildTrainingConfig)
    # Any strategy: a successive-halving screen of short trainings before the full ones
    # (gfpas.search.halving); epochs 0, none.
    halving: HalvingConfig = field(default_factory=HalvingConfig)
    # Distinct children a run may use (trained, or found in the shared cache).
    child_trainings: int = "${preset.search_child_trainings}"  # type: ignore[assignment]
    # es: controller iterations; random, evolution: draws, as many as the ES's evaluations in
    # this many iterations (penalised children included).
    max_iterations: int = "${preset.search_iterations}"  # type: ignore[assignment]
    start_depth: int = 1
    # Decoding offers only options after which the child can still be trained: its feature
    # map does not collapse and it can stay within reward.param_budget (gfpas.search.fit).
    # false: every option of the space, as the paper's controller (most children at depth 3-5
    # are then penalised).
    trainable_only: bool = True
    # null: as deep as the search space allows.
    max_depth: int | None = None
    # A depth has converged when the best reward of its last `window` iterations beats the
    # best before them by no more than `tolerance`.
    window: int = 2
    tolerance: float = 1.0e-4
    # Growth stops when this many depths in a row have not beaten the shallower depths' best
    # (1: the paper's rule, stop at the first that does not).
    patience: int = 1
    # es only (gfpas.search.loop.Exploration): start from the best of `screen` controllers
    # drawn from the paper's initialisation, each at a uniformly drawn depth (0: one
    # controller at start_depth, the paper's start); with `restarts`, start again from a new
    # screen once the search has converged after growth stopped; `elitist`: go on from a
    # perturbed controller whose child beats every child so far.
    screen: int = 0
    restarts: bool = False
    elitist: bool = False
    # The best child is written to conf/model/<export_name>.yaml under paths.root_dir; null
    # to skip. Never the name of a model the checkout ships (gfpas.schema.validate).
    export_name: str | None = None
    # The paper's network the export is in the report (its model.paper_network); null: none.
    export_paper_network: str | None = None

    def __post_init__(self) -> None:
        self.strategy = Strategy(self.strategy)
        check_paper_network("task.export_paper_network", self.export_paper_network)
        for key in ("child_trainings", "max_iterations", "start_depth", "window", "patience"):
            if getattr(self, key) < 1:
                raise ValueError(f"task.{key}={getattr(self, key)!r} is not allowed: must be >= 1")
        if self.max_depth is not None and self.max_depth < self.start_depth:
            raise ValueError(
                f"task.max_depth={self.max_depth!r} is not allowed: must be >= task.start_depth "
                f"({self.start_depth}) or null"
            )
        if self.tolerance < 0:
            raise ValueError(f"task.tolerance={self.tolerance!r} is not allowed: must be >= 0")
        if self.screen < 0:
            raise ValueError(f"task.screen={self.screen!r} is not allowed: must be >= 0")
        if self.restarts and not self.screen:
            raise ValueError(
                "task.restarts=true is not allowed with task.screen=0: a restart starts from "
                "a new screen; set task.screen >= 1"
            )
        if self.halving.epochs and self.halving.epochs >= self.child.epochs:
            raise ValueError(
                f"task.halving.epochs={self.halving.epochs!r} is not allowed with "
                f"task.child.epochs={self.child.epochs!r}: a screen must train fewer epochs "
                "than the shallowest child's full training (0: no screen)"
            )
        if self.export_name is not None:
            check_plain_name("task.export_name", self.export_name)


# The domains task=adapt may reward a policy in (`task.reward_on`).
REWARD_DOMAINS = ("source", "target")


class Init(str, Enum):
    demo = "demo"
    random = "random"


class Rollout(str, Enum):
    lockstep = "lockstep"
    one_at_a_time = "one_at_a_time"


@dataclass
class AdaptTaskConfig:
    name: str = "adapt"
    # The behavioural cloning a demo init starts from; its data's source/target domains are
    # the domains the policy is rewarded in, and its test split (target) measures Table 4.
    bc: BcTaskConfig = MISSING
    init: Init = Init.demo
    # The paper's reward settings: [target] (T), [source] (S), [source, target] (S+T).
    reward_on: list[str] = field(default_factory=lambda: ["target"])
    episodes_per_member: int = 1
    # Episodes per reward domain the centre policy drives at every iteration (fixed seeds).
    centre_episodes: int = "${preset.adapt_centre_episodes}"  # type: ignore[assignment]
    # layer_relative: noise in units of each layer's weight RMS; absolute: the paper's raw
    # noise on every weight (with optimizer=laplace: Laplace(0, 0.07)).
    perturbation: Perturbation = Perturbation.layer_relative
    # null: every layer is adapted (the paper). N: only the policy's last N layers (each a
    # weight tensor and its bias); the others keep their starting weights.
    last_layers: int | None = None
    # null: the noise scale is optimizer.scale. A percentage: the scale is chosen at the start
    # so that perturbed copies of the starting policy move its actions by this share of their
    # range on average, measured on `calibration_frames` validation frames (adapt/calibration.py).
    action_change_pct: float | None = None
    calibration_frames: int = 32
    # Target-domain episodes driven before and after adaptation by every setting (Table 4's
    # closed-loop columns); a test, not counted in the lifetime. They are the episodes
    # `task=evaluate domain=target` drives (its seeds, the domain's full episode length, not
    # episode_s), so the BC policy's figures are Table 2's target column and each episode is
    # driven by both policies: the gain is paired, episode by episode.
    target_test_episodes: int = "${preset.evaluate_episodes}"  # type: ignore[assignment]
    episode_s: float = "${preset.adapt_episode_s}"  # type: ignore[assignment]
    iterations: int = "${preset.adapt_iterations}"  # type: ignore[assignment]
    convergence: ConvergenceConfig = field(default_factory=ConvergenceConfig)
    stop_at_convergence: bool = True
    safeguard: SafeguardConfig = field(default_factory=SafeguardConfig)
    # lockstep: one batched forward per step for the population (evaluation.backend=process
    # or ray splits it across evaluation.workers); one_at_a_time: the reference, each policy
    # driven in turn (on any backend, each worker its own share).
    rollout: Rollout = Rollout.lockstep
    scene_condition: str = "rain_night"

    def __post_init__(self) -> None:
        self.init = Init(self.init)
        self.rollout = Rollout(self.rollout)
        self.perturbation = Perturbation(self.perturbation)
        if not self.reward_on or any(d not in REWARD_DOMAINS for d in self.reward_on):
            raise ValueError(
                f"task.reward_on={list(self.reward_on)} is not allowed: a non-empty list drawn "
                f"from {list(REWARD_DOMAINS)}"
            )
        for key in ("episodes_per_member", "centre_episodes", "iterations", "target_test_episodes"):
            if getattr(self, key) < 1:
                raise ValueError(f"task.{key}={getattr(self, key)!r} is not allowed: >= 1")
        if self.episode_s <= 0:
            raise ValueError(f"task.episode_s={self.episode_s!r} is not allowed: must be > 0")
        if self.action_change_pct is not None and not 0 < self.action_change_pct < 100:
            raise ValueError(
                f"task.action_change_pct={self.action_change_pct!r} is not allowed: null or a "
                "percentage in (0, 100)"
            )
        if self.last_layers is not None and self.last_layers < 1:
            raise ValueError(
                f"task.last_layers={self.last_layers!r} is not allowed: null (every layer) or >= 1"
            )
        if self.calibration_frames < 1:
            raise ValueError(
                f"task.calibration_frames={self.calibration_frames!r} is not allowed: >= 1"
            )


@dataclass
class ReportTaskConfig:
    name: str = "report"
    output_dir: str = "${paths.root_dir}/docs/report/${preset.name}"
    # Episodes averaged in the reward-per-episode plot (paper Fig. 4).
    reward_window: int = 10


# task.name → its schema, registered as `schema/<name>` (each conf/task/<name>.yaml names it);
# also the tasks `python -m gfpas task=<name>` can run.
TASK_CONFIGS: dict[str, type] = {
    "es_bench": EsBenchTaskConfig,
    "collect": CollectTaskConfig,
    "expert_eval": ExpertEvalTaskConfig,
    "describe": DescribeTaskConfig,
    "bc": BcTaskConfig,
    "search": SearchTaskConfig,
    "adapt": AdaptTaskConfig,
    "evaluate": EvaluateTaskConfig,
    "report": ReportTaskConfig,
}
