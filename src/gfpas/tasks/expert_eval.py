"""task=expert_eval: the scripted expert over N episodes of a domain, against its bar."""

from __future__ import annotations

import logging
from typing import Any

from omegaconf import DictConfig, OmegaConf

from gfpas.driving.dataset import episode_seed
from gfpas.driving.env import DriveEnv, as_domain
from gfpas.driving.rollout import expert_policy, run_episode
from gfpas.driving.safety import SafetyCounters
from gfpas.tracking import tags as tag_names
from gfpas.tracking.metrics import log_metrics
from gfpas.tracking.run import tracked_run
from gfpas.workers import worker_pool

log = logging.getLogger(__name__)


def _drive(job: tuple[dict, list[int]]) -> list[tuple[bool, dict]]:
    domain, seeds = job
    env = DriveEnv(as_domain(domain))
    return [
        (episode.crashed, episode.counters.to_dict())
        for episode in (run_episode(env, seed, expert_policy) for seed in seeds)
    ]


def run(cfg: DictConfig) -> dict[str, Any]:
    task = cfg.task
    domain = OmegaConf.to_container(cfg.domain, resolve=True, enum_to_str=True)
    # Seeds of their own ("val" stream, far from collection's ids), the same for every run.
    seeds = [episode_seed(cfg.seed, "val", 1_000_000 + k) for k in range(task.episodes)]
    chunks = [seeds[w :: task.workers] for w in range(task.workers) if seeds[w :: task.workers]]
    with tracked_run(
        cfg, run_name=f"expert-{cfg.domain.name}", tags={tag_names.DOMAIN: cfg.domain.name}
    ):
        with worker_pool(len(chunks)) as pool:
            results = [
                r for chunk in pool.map(_drive, [(domain, c) for c in chunks]) for r in chunk
            ]
        total = SafetyCounters()
        for _, counters in results:
            total.add(SafetyCounters.from_dict(counters))
        crash_free = 100.0 * sum(not crashed for crashed, _ in results) / len(results)
        per_km = total.per_km(total.lane_violations)
        meets = crash_free >= task.min_crash_free_pct and per_km <= task.max_lane_violations_per_km
        metrics = {
            "expert_eval/episodes": len(results),
            "expert_eval/crash_free_pct": crash_free,
            "expert_eval/crashes": total.crashes,
            "expert_eval/lane_violations": total.lane_violations,
            "expert_eval/lane_violations_per_km": per_km,
            "expert_eval/km": total.km,
            "expert_eval/meets_bar": float(meets),
        }
        log_metrics(metrics)
    log.info(
        "expert on %s: %.1f%% of %d episodes crash-free, %.2f lane violations/km over %.1f km: %s",
        cfg.domain.name,
        crash_free,
        len(results),
        per_km,
        total.km,
        "meets the bar" if meets else "BELOW the bar",
    )
    return metrics
