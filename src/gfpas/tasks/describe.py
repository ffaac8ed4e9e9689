"""task=describe: the layer table of `model` with output shapes and its parameter count."""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf

from gfpas.models.arch import ArchSpec
from gfpas.models.builder import describe


def run(cfg: DictConfig) -> str:
    spec = ArchSpec.from_dict(OmegaConf.to_container(cfg.model, resolve=True))
    text = f"model={cfg.model.name}  {spec.canonical()}\n{describe(spec)}"
    print(text)
    return text
