"""task=evaluate: drive a trained policy closed-loop in `domain` for N seeded episodes.

The policy is by default the behavioural cloning of `model` that `task.bc` describes (trained
first if it has not finished), or `task.policy`: a BehaviouralCloning checkpoint (a BC
`last.ckpt`, an adapted `policy.ckpt`) or a policy logged to MLflow (`runs:/<run id>/policy`,
`models:/<registered name>/<version>`). Reward %, crash-free %,
crashes/km and lane violations/km go to MLflow; per road and per condition its episodes,
crash-free %, reward % and crashes split into collisions and exits off the road
(`evaluate/by_road/<road>/...`, `evaluate/by_condition/<condition>/...`); every episode as a
row of `episodes.csv`; and the first `task.gif_episodes` episodes, as the policy saw them, as
GIFs under `episodes/`.

    python -m gfpas task=evaluate model=bojarski domain=target task.episodes=50
    python -m gfpas task=evaluate domain=target task.policy=state/adapt/<hash>/policy.ckpt
    python -m gfpas task=evaluate domain=target task.policy=models:/large-adapted-T/1

Episode seeds are those bc's closed-loop check drives (the "test" stream from 2,000,000), so
numbers are comparable across policies, and with `bc/eval_*`.
"""

from __future__ import annotations

import csv
import io
import logging
import tempfile
from pathlib import Path
from typing import Any

import mlflow
import numpy as np
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf
from PIL import Image

from gfpas import trained
from gfpas.atomic import atomic_write_text
from gfpas.models.cloning import BehaviouralCloning, load_policy_checkpoint
from gfpas.models.closed_loop import EPISODE_COLUMNS, breakdown, drive_policy, episode_rows
from gfpas.schema import model_spec
from gfpas.tracking import tags as tag_names
from gfpas.tracking.logged import MODEL_URI_SCHEMES, is_model_uri, load_policy
from gfpas.tracking.metrics import log_metrics
from gfpas.tracking.run import tracked_run, tracking_uri

log = logging.getLogger(__name__)

# Where the MLflow run keeps the recorded episodes, and the table of every episode driven.
GIF_ARTIFACT_DIR = "episodes"
EPISODES_CSV = "episodes.csv"
# The groups of evaluate/by_<key>/<value>/<metric>.
BREAKDOWN_KEYS = ("road", "condition")


def write_episodes_csv(rows: list[dict[str, object]], path: Path) -> Path:
    """One row per episode (EPISODE_COLUMNS), for a spreadsheet or pandas."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=EPISODE_COLUMNS)
    writer.writeheader()
    writer.writerows(rows)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, text.getvalue())
    return path


def write_gif(frames: list[np.ndarray], path: Path, fps: int) -> Path:
    """One GIF frame per observation, upscaled 2x (nearest neighbour) to be watchable."""
    images = [Image.fromarray(frame.repeat(2, axis=0).repeat(2, axis=1)) for frame in frames]
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(path, save_all=True, append_images=images[1:], duration=1000 // fps, loop=0)
    return path


def resolve_checkpoint(cfg: DictConfig) -> Path:
    """The checkpoint file `task.policy` names, or bc's final checkpoint of `model` (trained
    first if missing)."""
    given = cfg.task.policy
    if given is None:
        return trained.ensure_trained(trained.as_bc_config(cfg))
    path = Path(given).expanduser()
    candidates = [path] if path.is_absolute() else [path, Path(cfg.paths.root_dir) / path]
    for candidate in candidates:
        if candidate.is_file():
            return candidate.resolve()
    raise FileNotFoundError(
        f"task.policy={given!r}: no checkpoint file at "
        + " or ".join(str(c.resolve()) for c in candidates)
        + f" (an MLflow policy starts with one of {list(MODEL_URI_SCHEMES)})"
    )


def load_evaluated_policy(cfg: DictConfig) -> tuple[BehaviouralCloning, str, str]:
    """(policy, where it came from, its source tag: bc | checkpoint | mlflow)."""
    given = cfg.task.policy
    if given is not None and is_model_uri(given):
        mlflow.set_tracking_uri(tracking_uri(cfg))
        return load_policy(given), given, "mlflow"
    checkpoint = resolve_checkpoint(cfg)
    if given is None:
        remedy = trained.retrain_remedy(checkpoint.parent)
    else:
        remedy = (
            f"make task.policy={given!r} again with the task that wrote it, or copy it with "
            "its checksum file"
        )
    model = load_policy_checkpoint(checkpoint, remedy, map_location="cpu")
    return model, str(checkpoint), "bc" if given is None else "checkpoint"


def output_dir(cfg: DictConfig) -> Path:
    """Hydra's output dir of this run; outside Hydra's app, a fresh one under paths.root_dir."""
    if HydraConfig.initialized():
        return Path(HydraConfig.get().runtime.output_dir)
    base = Path(cfg.paths.root_dir) / "outputs" / "evaluate"
    base.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(dir=base))


def run(cfg: DictConfig) -> dict[str, Any]:
    task = cfg.task
    model, policy, source = load_evaluated_policy(cfg)
    configured = model_spec(cfg.model)
    if model.spec.to_dict() != configured.to_dict():
        log.warning(
            "the policy's architecture is not model=%s's: the gfpas.model tag names the "
            "config's model, the policy driven is %s",
            cfg.model.name,
            policy,
        )
    domain = OmegaConf.to_container(cfg.domain, resolve=True, enum_to_str=True)
    tags = {
        **tag_names.model_tags(cfg.model),
        tag_names.DOMAIN: cfg.domain.name,
        tag_names.POLICY: policy,
        # bc: the BC training of `model` (Table 2's driving columns); checkpoint: a given file;
        # mlflow: a logged policy.
        tag_names.POLICY_SOURCE: source,
    }
    with tracked_run(
        cfg, run_name=f"evaluate-{cfg.model.name}-{cfg.domain.name}", tags=tags
    ) as run_id:
        result = drive_policy(
            model, domain, task.episodes, cfg.seed, task.gif_episodes, cfg.progress_every_s
        )
        metrics = {f"evaluate/{k}": v for k, v in result.metrics.items()}
        groups = {key: breakdown(result.episodes, key) for key in BREAKDOWN_KEYS}
        for key, by_value in groups.items():
            for value, group in by_value.items():
                metrics.update({f"evaluate/by_{key}/{value}/{k}": v for k, v in group.items()})
        log_metrics(metrics)
        out = output_dir(cfg)
        table = write_episodes_csv(episode_rows(result.episodes), out / EPISODES_CSV)
        if run_id is not None:
            mlflow.log_artifact(str(table))
        gifs = []
        if result.frames:
            for k, frames in enumerate(result.frames):
                gif = write_gif(frames, out / f"episode-{k:03d}.gif", task.gif_fps)
                if run_id is not None:
                    mlflow.log_artifact(str(gif), GIF_ARTIFACT_DIR)
                gifs.append(str(gif))
    log.info(
        "evaluate model=%s (%s) in %s: %.1f%% of %d episodes crash-free, %.2f crashes/km, "
        "%.2f lane violations/km over %.2f km, reward %.1f%% ± %.1f%s",
        cfg.model.name,
        policy,
        cfg.domain.name,
        result.metrics["crash_free_pct"],
        task.episodes,
        result.metrics["crashes_per_km"],
        result.metrics["lane_violations_per_km"],
        result.metrics["km"],
        result.metrics["reward_pct"],
        result.metrics["reward_pct_std"],
        f"; GIF {gifs[0]}" if gifs else "",
    )
    for road, group in groups["road"].items():
        log.info(
            "  %s: %d of %d episodes crashed (%d collisions, %d off the road), reward %.1f%%",
            road,
            group["collisions"] + group["off_road"],
            group["episodes"],
            group["collisions"],
            group["off_road"],
            group["reward_pct"],
        )
    return {
        "run_id": run_id,
        **metrics,
        "policy": policy,
        "gif": gifs[0] if gifs else None,
        "gifs": gifs,
        "episodes_csv": str(table),
    }
