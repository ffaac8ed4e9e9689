"""The Hydra application behind `python -m gfpas`.

It lives in an importable module (not `__main__`) so that launcher workers, which unpickle the
task function, import it and with it the resolvers and schemas below.
"""

from __future__ import annotations

import functools
import logging
import os
from collections.abc import Callable
from typing import Any

import hydra
from hydra._internal.config_loader_impl import ConfigLoaderImpl
from hydra.core.hydra_config import HydraConfig
from hydra.errors import ConfigCompositionException
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigAttributeError, ConfigKeyError

from gfpas import schema
from gfpas.output import configure_output
from gfpas.tasks import run_task
from gfpas.termination import signals_raise
from gfpas.tracking.store import checkout_root, project_root

log = logging.getLogger(__name__)

CONF_DIR = schema.CONF_DIR

# highway-env renders through pygame: "dummy" silently draws all-black frames.
os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
OmegaConf.register_new_resolver("gfpas.project_root", project_root, replace=True)
OmegaConf.register_new_resolver("gfpas.checkout_root", checkout_root, replace=True)
schema.register()


def _list_valid_keys(error: ConfigCompositionException) -> None:
    """End the message of a composition error for a key the config lacks (a misspelt
    override or a misspelt key in a YAML file) with the keys that node has.

    OmegaConf's error says only "Key 'epoch' not in 'BcTaskConfig'". Hydra prints the error,
    then, for a failed override, its cause: the last of them printed gets the list.
    """
    override = error.__cause__
    missing = override or error.__context__
    if not isinstance(missing, ConfigAttributeError | ConfigKeyError):
        return
    node = missing.parent_node
    if not isinstance(node, DictConfig):
        return
    printed_last = override if override is not None else error
    valid = ", ".join(str(key) for key in node)
    printed_last.args = (f"{printed_last}\n    valid keys: {valid}",)
    if override is not None:
        override.msg = printed_last.args[0]  # what ConfigKeyError prints, not its args


def _listing_valid_keys(load: Callable[..., DictConfig]) -> Callable[..., DictConfig]:
    @functools.wraps(load)
    def load_configuration(*args: Any, **kwargs: Any) -> DictConfig:
        try:
            return load(*args, **kwargs)
        except ConfigCompositionException as error:
            _list_valid_keys(error)
            raise

    return load_configuration


# Hydra composes every config (the app's, each sweep job's, the compose API's) here, and
# prints its errors before the app runs: the only place to add the list to them.
ConfigLoaderImpl.load_configuration = _listing_valid_keys(ConfigLoaderImpl.load_configuration)


def share_cores_with_sibling_jobs() -> None:
    """In a sweep whose launcher runs n_jobs jobs side by side, give each job its share of the
    cores: torch threads outnumbering the cores spin in OpenMP barriers, and a 2-core machine
    ran convolutions 10-100x slower that way (measured here)."""
    if not HydraConfig.initialized():
        return
    hydra_cfg = HydraConfig.get()
    n_jobs = hydra_cfg.launcher.get("n_jobs") if hydra_cfg.mode == RunMode.MULTIRUN else None
    if n_jobs and n_jobs > 1:
        # Here, not at the top: torch takes seconds to import, and the app's other paths
        # (`--help`, task=describe) never touch it.
        import torch

        torch.set_num_threads(max(1, (os.cpu_count() or 1) // n_jobs))


def _finished_run_of(cfg: DictConfig) -> str | None:
    # MLflow (half a second to import) only for a run that asks to reuse one.
    from gfpas.tracking.run import finished_run_of

    return finished_run_of(cfg)


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
def main(cfg: DictConfig) -> Any:
    schema.validate(cfg)
    configure_output(cfg.verbose)
    # SIGTERM and Ctrl-C end the run KILLED in MLflow, never silently or mid-write.
    with signals_raise():
        if cfg.reuse_finished and (done := _finished_run_of(cfg)) is not None:
            log.info("task=%s: reused run %s, which finished with this config", cfg.task.name, done)
            return {"run_id": done, "reused": True}
        share_cores_with_sibling_jobs()
        return run_task(cfg)
