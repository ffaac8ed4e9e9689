"""A resolved config as MLflow params (flattened, dotted keys) and as an artifact."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from omegaconf import DictConfig, OmegaConf

from gfpas.driving.frame import frame_format
from gfpas.identity import digest

# MLflow 3 refuses params longer than this; the full value stays in the config artifact.
MAX_PARAM_LENGTH = 6000

# Keys (dotted paths) that say where a run writes or how it is executed, not what it computes.
NON_IDENTITY_KEYS = (
    "tracking",
    "paths",
    "evaluation",
    "resume",
    "reuse_finished",
    "progress_every_s",
    "verbose",
    "task.checkpoint_every",
)


def flatten(tree: Any, prefix: str = "") -> dict[str, str]:
    out: dict[str, str] = {}
    if isinstance(tree, dict):
        for key, value in tree.items():
            out.update(flatten(value, f"{prefix}{key}."))
    elif isinstance(tree, list) and any(isinstance(v, dict | list) for v in tree):
        for index, value in enumerate(tree):
            out.update(flatten(value, f"{prefix}{index}."))
    else:
        out[prefix[:-1]] = str(tree)[:MAX_PARAM_LENGTH]
    return out


def resolved_container(cfg: DictConfig) -> dict[str, Any]:
    return OmegaConf.to_container(cfg, resolve=True, enum_to_str=True)


def config_hash(cfg: DictConfig, exclude: Iterable[str] = NON_IDENTITY_KEYS) -> str:
    """A stable digest of what a run computes: its resolved config minus where/how it runs,
    plus the frame's format (set in code, not config, and what every policy sees).

    Of the preset only its name counts: its other fields reach a run only through the task's,
    model's and optimizer's fields that interpolate them (conf/preset/*.yaml), which the
    digest holds resolved, so a field added to a preset does not change the identity of runs
    that never read it. The name stays, because the report finds a preset's runs by it."""
    tree = {**resolved_container(cfg), "frame_format": frame_format()}
    tree["preset"] = {"name": tree["preset"]["name"]}
    for dotted in exclude:
        *parents, leaf = dotted.split(".")
        node = tree
        for key in parents:
            node = node.get(key, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict):
            node.pop(leaf, None)
    return digest(tree)
