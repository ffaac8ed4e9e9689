"""What a stage computes, as a name: the digest that keys its state directory.

A stage's result depends on some top-level nodes of its config and on the frame's format,
which is set in code (`gfpas.driving.frame`): two configs that agree on those keys name the
same checkpoints, and a camera that draws differently names others.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from typing import Any

from omegaconf import DictConfig, OmegaConf

from gfpas.driving.frame import frame_format


def digest(tree: Any) -> str:
    """A stable 12-hex digest of a JSON-able tree: the one recipe for every name a result is
    stored under (state directories, datasets, the child cache, the reuse test)."""
    return hashlib.sha256(json.dumps(tree, sort_keys=True, default=str).encode()).hexdigest()[:12]


def identity(cfg: DictConfig, keys: Iterable[str]) -> str:
    """The digest of `cfg`'s resolved `keys` and the frame's format."""
    tree = OmegaConf.to_container(cfg, resolve=True, enum_to_str=True)
    return digest({**{key: tree[key] for key in keys}, "frame_format": frame_format()})
