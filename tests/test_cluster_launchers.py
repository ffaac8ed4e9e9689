"""Sweeps through the cluster launchers: each of 4 jobs FINISHED under its sweep's parent run.

`hydra/launcher=ray_cluster` starts a local Ray instance (RAY_ADDRESS unset), as it would join a
cluster with RAY_ADDRESS set; `hydra/launcher=submitit_local` runs the jobs submitit would hand
to SLURM as local processes.
"""

from __future__ import annotations

import pytest

from tests.test_tracking import assert_jobs_finished_under_one_parent

SWEEP = ["preset=smoke", "-m", "optimizer=laplace,rademacher", "optimizer.estimator=es,spsa"]


@pytest.mark.parametrize(
    ("plugin", "launcher"),
    [
        # In the `cluster` extra (pip install -e '.[cluster]'), not in dev: see pyproject.toml.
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
    pytest.importorskip(f"hydra_plugins.{plugin}")
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    run_cli(*SWEEP, *launcher, timeout=400)
    jobs = [f"sphere-10-{n}-{e}" for n in ("laplace", "rademacher") for e in ("es", "spsa")]
    assert_jobs_finished_under_one_parent(store, jobs)
