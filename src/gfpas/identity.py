"""What a stage computes, as a name: the digest that keys its state directory.

A stage's result depends on some top-level nodes of its config and on the frame's format,
which is set in code (`gfpas.driving.frame`): two configs that agree on those keys name the
same checkpoints, and a camera that draws differently names others.
"""

from __future__ import annotations

from collections.abc import Iterable

from omegaconf import DictConfig

from gfpas.driving.frame import frame_format
from gfpas.tracking.params import digest, resolved_container


def identity(cfg: DictConfig, keys: Iterable[str]) -> str:
    """The digest of `cfg`'s resolved `keys` and the frame's format."""
    tree = resolved_container(cfg)
    return digest({**{key: tree[key] for key in keys}, "frame_format": frame_format()})
