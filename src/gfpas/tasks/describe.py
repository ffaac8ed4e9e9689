"""task=describe: the layer table of `model` with output shapes and its parameter count."""

from __future__ import annotations

from omegaconf import DictConfig

from gfpas.models.builder import describe
from gfpas.schema import model_spec


def run(cfg: DictConfig) -> str:
    spec = model_spec(cfg.model)
    text = f"model={cfg.model.name}  {spec.canonical()}\n{describe(spec)}"
    print(text)
    return text
