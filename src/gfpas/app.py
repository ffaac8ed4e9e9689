"""The Hydra application behind `python -m gfpas`.

It lives in an importable module (not `__main__`) so that launcher workers, which unpickle the
task function, import it and with it the resolvers and schemas below.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from gfpas import schema
from gfpas.tasks import run_task
from gfpas.tracking.store import project_root

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"

# highway-env renders through pygame: "dummy" silently draws all-black frames.
os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
OmegaConf.register_new_resolver("gfpas.project_root", project_root, replace=True)
schema.register()


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
def main(cfg: DictConfig) -> Any:
    schema.validate(cfg)
    return run_task(cfg)
