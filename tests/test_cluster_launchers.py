"""Sweeps through the cluster launchers: each of 4 jobs FINISHED under its sweep's parent run.

`hydra/launcher=ray_cluster` starts a local Ray instance (RAY_ADDRESS unset), as it would join a
cluster with RAY_ADDRESS set; `hydra/launcher=submitit_local` runs the jobs submitit would hand
to SLURM as local processes.
"""

from __future__ import annotations

import pytest

from tests.test_tracking import all_runs

SWEEP = ["preset=smoke", "-m", "optimizer=laplace,rademacher", "optimizer.estimator=es,spsa"]


def assert_four_jobs_under_one_parent(store) -> None:
    runs = all_runs(store)
    (parent,) = [r for r in runs if r.data.tags.get("gfpas.role") == "sweep"]
    children = [r for r in runs if r is not parent]
    assert parent.info.status == "FINISHED"
    assert sorted(r.info.run_name for r in children) == [
        "sphere-10-laplace-es",
        "sphere-10-laplace-spsa",
        "sphere-10-rademacher-es",
        "sphere-10-rademacher-spsa",
    ]
    for child in children:
        assert child.data.tags["mlflow.parentRunId"] == parent.info.run_id
        assert child.info.status == "FINISHED"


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
    assert_four_jobs_under_one_parent(store)
