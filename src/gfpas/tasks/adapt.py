"""task=adapt: safe policy adaptation (paper Sec. 3.3): a policy's weights optimised by the
gradient-free engine against the driving reward in the target domain, the source, or both.

`task.init=demo` starts from behavioural cloning on source demonstrations (trained first if it
has not been); `random` from a fresh initialisation. Every episode of every perturbed policy
counts toward the lifetime's crashes and lane violations. At the end the run logs the policy's
loss on the target-domain test split (paper Table 4) and its predictions on a scene where
braking is right (Table 5), before and after adaptation.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import ArrayLike
from omegaconf import DictConfig, OmegaConf

from gfpas import trained
from gfpas.adapt.calibration import calibrated_scale
from gfpas.adapt.lifetime import Lifetime, averaged_reward
from gfpas.adapt.loop import AdaptPlan, AdaptRecord, AdaptStep, AdaptStopped, CentreDriven, adapt
from gfpas.adapt.policy import Parameterisation, PolicyFamily
from gfpas.adapt.rollouts import DrivingEvaluator
from gfpas.demonstrations import ensure_dataset
from gfpas.device import torch_device
from gfpas.driving.actions import LABELS
from gfpas.driving.dataset import DemoSplit
from gfpas.driving.domains import DomainConfig
from gfpas.driving.env import as_domain
from gfpas.driving.scenes import stalled_car_frame
from gfpas.es.backends import make_backend
from gfpas.es.checkpoint import Checkpointer
from gfpas.es.engine import GradientFreeOptimizer
from gfpas.identity import identity
from gfpas.models.cloning import BehaviouralCloning, load_policy_checkpoint, save_policy
from gfpas.models.closed_loop import drive_policy
from gfpas.models.data import DemoDataModule
from gfpas.schema import model_spec
from gfpas.tasks.configs import REWARD_DOMAINS, Init, Rollout
from gfpas.tasks.step_metrics import es_step_metrics
from gfpas.tracking import tags as tag_names
from gfpas.tracking.logged import log_demonstrations, log_policy, version_tags
from gfpas.tracking.metrics import log_metrics
from gfpas.tracking.run import tracked_run

log = logging.getLogger(__name__)

# The adapted policy, a BehaviouralCloning checkpoint that task=evaluate drives.
ADAPTED_POLICY = "policy.ckpt"
# A random initialisation has seen no demonstrations, so no dataset statistics either.
RANDOM_INIT_MEAN, RANDOM_INIT_STD = [127.5] * 3, [64.0] * 3


def setting_name(reward_on: list[str]) -> str:
    return "+".join({"source": "S", "target": "T"}[d] for d in reward_on)


def registered_policy_name(cfg: DictConfig) -> str:
    """The model-registry name of an adapted policy: <model>-adapted-<setting> from
    demonstrations (e.g. large-adapted-T), <model>-random-adapted-<setting> from scratch."""
    init = "" if cfg.task.init is Init.demo else "random-"
    return f"{cfg.model.name}-{init}adapted-{setting_name(list(cfg.task.reward_on))}"


def initial_policy(cfg: DictConfig) -> BehaviouralCloning:
    if cfg.task.init is Init.demo:
        checkpoint = trained.ensure_trained(trained.as_bc_config(cfg))
        # Adaptation runs on the CPU, wherever the policy was trained (gfpas.device).
        return load_policy_checkpoint(
            checkpoint, trained.retrain_remedy(checkpoint.parent), map_location="cpu"
        )
    torch.manual_seed(cfg.seed)
    spec = model_spec(cfg.model)
    return BehaviouralCloning(spec.to_dict(), RANDOM_INIT_MEAN, RANDOM_INIT_STD)


def policy_report(
    family: PolicyFamily,
    weights: np.ndarray,
    test_loader,
    scene,
    target,
    episodes,
    seed,
    progress_every_s: float,
) -> tuple[dict, np.ndarray]:
    """Table 4's test losses and closed-loop target reward, and Table 5's scene predictions,
    of the policy with `weights`; and the reward % of each target episode it drove."""
    model = family.load(weights)
    losses = model.split_losses(test_loader)
    prediction = family.act(weights[None], scene[None])[0]
    driven = drive_policy(model, target, episodes, seed, 0, progress_every_s)
    metrics = {
        **{f"test_{name}_mse": value for name, value in losses.items()},
        **{f"scene_{label}": float(prediction[i]) for i, label in enumerate(LABELS)},
        "target_reward_pct": driven.metrics["reward_pct"],
        "target_crash_free_pct": driven.metrics["crash_free_pct"],
        # The reward counts steps, not distance: a policy that crawls scores as well as one
        # that drives, so the distance is reported beside it.
        "target_km": driven.metrics["km"],
    }
    return metrics, np.array([episode.reward_pct for episode in driven.episodes])


def paired_gain(before: ArrayLike, after: ArrayLike, on: str) -> dict[str, float]:
    """The adapted policy's reward % minus the starting one's on the same episodes (`on`: the
    target test episodes, or the centre's fixed ones): mean, its standard error (episode to
    episode), and how many episodes each drove better."""
    gain = np.asarray(after, dtype=float) - np.asarray(before, dtype=float)
    se = float(np.std(gain, ddof=1) / np.sqrt(gain.size)) if gain.size > 1 else float("nan")
    return {
        f"{on}_reward_gain_pct": float(gain.mean()),
        f"{on}_reward_gain_se_pct": se,
        f"{on}_episodes_better": int(np.count_nonzero(gain > 0)),
        f"{on}_episodes_worse": int(np.count_nonzero(gain < 0)),
    }


def target_test_domain(cfg: DictConfig) -> DomainConfig:
    """The target domain as `task=evaluate domain=target` drives it (its full episode length,
    not task.episode_s): Table 4's closed-loop test drives that task's episodes."""
    return as_domain(cfg.task.bc.data.target)


def run(cfg: DictConfig) -> dict[str, Any]:
    task = cfg.task
    reward_on = list(task.reward_on)
    data = task.bc.data
    root = ensure_dataset(data, cfg.seed, cfg.paths.data_dir, cfg.progress_every_s)
    model = initial_policy(cfg)
    # The population's batched forward passes run on `device`; the rest of adaptation on the CPU.
    family = PolicyFamily(model, torch_device(cfg.device.value))
    parameterisation = Parameterisation.of(family, task.perturbation, task.last_layers)
    theta0 = parameterisation.origin
    domains = {
        name: as_domain(
            {**OmegaConf.to_container(data[name], resolve=True), "episode_s": task.episode_s}
        )
        for name in REWARD_DOMAINS
    }
    test_domain = target_test_domain(cfg)
    container = OmegaConf.to_container(cfg, resolve=True, enum_to_str=True)
    keys = ("model", "task", "optimizer", "seed")
    state_dir = Path(cfg.paths.state_dir) / "adapt" / identity(cfg, keys)
    checkpointer = Checkpointer(state_dir)
    setting = setting_name(reward_on)
    tags = {
        **tag_names.model_tags(cfg.model),
        tag_names.INIT: container["task"]["init"],
        tag_names.REWARD_ON: setting,
        tag_names.NOISE: container["optimizer"]["noise"],
        tag_names.ESTIMATOR: container["optimizer"]["estimator"],
        tag_names.DATASET: root.name,
    }
    plan = AdaptPlan(
        tuple(reward_on),
        task.episodes_per_member,
        task.centre_episodes,
        task.iterations,
        OmegaConf.to_object(task.convergence),
        task.stop_at_convergence,
        OmegaConf.to_object(task.safeguard),
    )
    test_loader = DemoDataModule(root, batch_size=256).test_dataloader()
    scene = stalled_car_frame(domains["target"], task.scene_condition)
    name = f"adapt-{cfg.model.name}-{container['task']['init']}-{setting}"
    with tracked_run(cfg, run_name=name, tags=tags, state_dir=state_dir) as run_id:
        # Only under the run's lock on the state directory: a run of this config may be live.
        if not cfg.resume:
            checkpointer.path.unlink(missing_ok=True)
        # The test split measures Table 4; the demonstrations a demo init learnt from are the
        # inputs of its bc run.
        log_demonstrations(root, ("test",))
        report = functools.partial(
            policy_report,
            family,
            test_loader=test_loader,
            scene=scene,
            target=test_domain,
            episodes=task.target_test_episodes,
            seed=cfg.seed,
            progress_every_s=cfg.progress_every_s,
        )
        before, before_rewards = report(theta0)
        optimizer_cfg = OmegaConf.to_object(cfg.optimizer)
        # The noise scale (calibrated when task.action_change_pct asks for an effect) and how
        # far it moves the starting policy's actions, measured either way.
        scale, moved = calibrated_scale(
            family,
            parameterisation,
            _calibration_frames(root, task.calibration_frames),
            optimizer_cfg.noise,
            task.action_change_pct,
            optimizer_cfg.scale,
            cfg.seed,
        )
        if task.action_change_pct is not None:
            log.info(
                "noise scale %.4g (optimizer.scale %.4g) moves the starting policy's actions by "
                "%.2f %% of their range (task.action_change_pct=%s)",
                scale,
                optimizer_cfg.scale,
                moved,
                task.action_change_pct,
            )
            optimizer_cfg = dataclasses.replace(optimizer_cfg, scale=scale)
        log_metrics({"adapt/noise_scale": scale, "adapt/start_action_change_pct": moved})
        optimizer = GradientFreeOptimizer(optimizer_cfg)
        setup = functools.partial(
            DrivingEvaluator,
            family,
            parameterisation,
            domains,
            together=cfg.task.rollout is Rollout.lockstep,
        )
        with make_backend(
            cfg.evaluation.backend.value,
            cfg.evaluation.workers,
            cfg.evaluation.ray_address,
            setup,
        ) as backend:
            state, lifetime = adapt(
                optimizer,
                theta0.size,
                backend,
                plan,
                cfg.seed,
                checkpointer,
                cfg.progress_every_s,
                observe=log_adapt_record,
            )
        adapted = parameterisation.weights(state.theta)
        after, after_rewards = report(adapted)
        policy = family.load(adapted)
        save_policy(policy, state_dir / ADAPTED_POLICY)
        log_policy(policy, registered_policy_name(cfg), version_tags(cfg))
        metrics = _final_metrics(lifetime, state.wall_time_s, plan, before, after, parameterisation)
        metrics.update(
            {
                f"adapt/{k}": v
                for k, v in paired_gain(before_rewards, after_rewards, "target").items()
            }
        )
        log_metrics(metrics)
    log.info(
        "adapt %s (%s, %s): converged=%s, %d crashes and %d lane violations in %d episodes; "
        "centre reward %.1f %% at the start, %.1f %% at the end",
        cfg.model.name,
        container["task"]["init"],
        setting,
        lifetime.at_convergence is not None,
        lifetime.counters.crashes,
        lifetime.counters.lane_violations,
        lifetime.counters.episodes,
        metrics["adapt/initial_centre_reward_pct"],
        metrics["adapt/final_centre_reward_pct"],
    )
    return {
        "run_id": run_id,
        "state_dir": str(state_dir),
        "policy": str(state_dir / ADAPTED_POLICY),
        "lifetime": lifetime.to_json(),
        **metrics,
    }


def _calibration_frames(root: Path, count: int) -> np.ndarray:
    """`count` validation frames spread evenly over the split."""
    split = DemoSplit(root, "val")
    return np.stack([split[int(i)][0] for i in np.linspace(0, len(split) - 1, count).astype(int)])


def log_adapt_record(record: AdaptRecord) -> None:
    """The adaptation loop's records as metrics: the centre's drive at step = its iteration,
    an update's at step = the update's iteration (lifetime counters included), each episode
    at step = its index over the lifetime."""
    if isinstance(record, CentreDriven):
        paired = {}
        if not np.isnan(record.paired_margin_pct):
            paired["adapt/paired_margin_pct"] = record.paired_margin_pct
            paired["adapt/paired_error_pct"] = record.paired_error_pct
        log_metrics(
            {
                "adapt/centre_reward_pct": record.reward_pct,
                "adapt/centre_crashes": record.lifetime.centre_counters.crashes,
                "adapt/kept_centre_reward_pct": record.kept_reward_pct,
                "adapt/undone_steps": record.lifetime.undone_steps,
                "adapt/step_scale": record.step_scale,
                **paired,
            },
            step=record.iteration,
        )
    elif isinstance(record, AdaptStep):
        rewards = record.member_rewards_pct
        log_metrics(
            {
                **es_step_metrics(record.state, record.info),
                "adapt/reward_pct": float(rewards.mean()),
                "adapt/best_member_reward_pct": float(rewards.max()),
                "adapt/averaged_reward_pct": record.averaged_reward_pct,
                "adapt/centre_step_rms": record.centre_step_rms,
            },
            step=record.info.iteration,
        )
        _log_counters(record.lifetime, record.state.wall_time_s, step=record.info.iteration)
        episode_rewards = record.lifetime.episode_rewards
        for index in range(record.first_episode, len(episode_rewards)):
            log_metrics({"adapt_episode/reward_pct": episode_rewards[index]}, step=index)
    elif isinstance(record, AdaptStopped):
        _log_counters(record.lifetime, record.state.wall_time_s, step=record.state.iteration)


def _log_counters(lifetime: Lifetime, wall_time_s: float, step: int) -> None:
    counters = lifetime.counters
    log_metrics(
        {
            "adapt/cumulative_crashes": counters.crashes,
            "adapt/cumulative_lane_violations": counters.lane_violations,
            "adapt/episodes": counters.episodes,
            "adapt/env_steps": counters.steps,
            "adapt/km": counters.km,
            "adapt/driving_time_s": counters.driving_time_s,
            "adapt/wall_time_s": wall_time_s,
        },
        step=step,
    )


def _final_metrics(
    lifetime: Lifetime,
    wall_time_s: float,
    plan: AdaptPlan,
    before: dict,
    after: dict,
    parameterisation: Parameterisation,
) -> dict[str, float]:
    counters = lifetime.counters
    at = lifetime.at_convergence
    metrics = {
        "adapt/params": parameterisation.origin.size,
        "adapt/adapted_params": int(np.count_nonzero(parameterisation.scale)),
        "adapt/converged": float(at is not None),
        "adapt/initial_centre_reward_pct": lifetime.centre_rewards[0],
        "adapt/final_centre_reward_pct": lifetime.kept_rewards[-1],
        "adapt/last_driven_centre_reward_pct": lifetime.centre_rewards[-1],
        "adapt/best_centre_reward_pct": max(lifetime.centre_rewards),
        "adapt/total_undone_steps": lifetime.undone_steps,
        "adapt/centre_iterations": len(lifetime.centre_rewards),
        "adapt/total_centre_crashes": lifetime.centre_counters.crashes,
        "adapt/total_crashes": counters.crashes,
        "adapt/total_lane_violations": counters.lane_violations,
        "adapt/total_episodes": counters.episodes,
        "adapt/total_env_steps": counters.steps,
        "adapt/total_driving_time_s": counters.driving_time_s,
        "adapt/total_wall_time_s": wall_time_s,
    }
    if lifetime.episode_rewards:
        # Absent, not NaN, where no perturbed policy drove (converged at iteration 0).
        metrics["adapt/final_averaged_reward_pct"] = averaged_reward(
            lifetime.episode_rewards, plan.convergence.window
        )
    start, kept = lifetime.start_centre_episode_rewards, lifetime.kept_centre_episode_rewards
    if start and kept:
        # Absent for a run resumed from a checkpoint that did not keep them.
        metrics.update({f"adapt/{k}": v for k, v in paired_gain(start, kept, "centre").items()})
    if at is not None:
        metrics.update({f"adapt/until_convergence_{k}": v for k, v in at.items()})
    metrics.update({f"adapt/initial_{k}": v for k, v in before.items()})
    metrics.update({f"adapt/final_{k}": v for k, v in after.items()})
    return metrics
