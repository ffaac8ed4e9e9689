"""Sweeps through the cluster launchers: each of 4 jobs FINISHED under its sweep's parent run.

`hydra/launcher=ray_cluster` starts a local Ray instance (RAY_ADDRESS unset), as it would join a
cluster with RAY_ADDRESS set; `hydra/launcher=submitit_local` runs the jobs submitit would hand
to SLURM as local processes.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import pytest

from tests.test_tracking import assert_jobs_finished_under_one_parent

SWEEP = ["preset=smoke", "-m", "optimizer=laplace,rademacher", "optimizer.estimator=es,spsa"]
# Where `make install` puts hydra-ray-launcher, outside the venv's packages (see the Makefile).
RAY_LAUNCHER_DIR = Path(sys.prefix) / "plugins" / "hydra-ray-launcher"


def plugin_path(plugin: str) -> dict[str, str]:
    """The environment under which a `python -m gfpas` subprocess finds the launcher plugin:
    none added when this process finds it (an install with the `cluster` extra); else the
    directory `make install` put hydra-ray-launcher in, on PYTHONPATH."""
    if importlib.util.find_spec(f"hydra_plugins.{plugin}") is not None:
        return {}
    if plugin == "hydra_ray_launcher" and RAY_LAUNCHER_DIR.is_dir():
        path = os.pathsep.join(filter(None, [str(RAY_LAUNCHER_DIR), os.environ.get("PYTHONPATH")]))
        return {"PYTHONPATH": path}
    pytest.skip(f"hydra_plugins.{plugin} is not installed (make install puts both in place)")


@pytest.mark.parametrize(
    ("plugin", "launcher"),
    [
        # Not in the dev extra, but beside it (RAY_LAUNCHER_DIR); pyproject.toml says why.
        (
            "hydra_ray_launcher",
            ["hydra/launcher=ray_cluster", "hydra.launcher.ray.init.num_cpus=2"],
        ),
        (
            "hydra_submitit_launcher",
            ["hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10"],
        ),
    ],
    ids=["ray", "submitit_local"],
)
def test_a_sweep_on_a_cluster_launcher_finishes_every_job_under_its_parent(
    run_cli, store, plugin, launcher, monkeypatch
):
    env = plugin_path(plugin)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    run_cli(*SWEEP, *launcher, timeout=400, env=env)
    jobs = [f"sphere-10-{n}-{e}" for n in ("laplace", "rademacher") for e in ("es", "spsa")]
    assert_jobs_finished_under_one_parent(store, jobs)
