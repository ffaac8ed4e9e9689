"""evaluation.backend=ray on a 2-node local Ray cluster: the same iterates as serial, whether
an actor reads the population from this node's shared memory or from the object store."""

from __future__ import annotations

import numpy as np
import pytest

from gfpas.es import (
    GradientFreeOptimizer,
    OptimizerConfig,
    RayBackend,
    SerialBackend,
    objectives,
    optimize,
)

ray = pytest.importorskip("ray")  # in the dev extra: CI runs these
from ray.cluster_utils import Cluster  # noqa: E402


@pytest.fixture(scope="module")
def cluster():
    """A head and a worker node of one CPU each, on this machine (127.0.0.1)."""
    nodes = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    nodes.add_node(num_cpus=1)
    nodes.wait_for_nodes()
    ray.init(address=nodes.address, include_dashboard=False, log_to_driver=False)
    try:
        yield nodes
    finally:
        ray.shutdown()
        nodes.shutdown()


@pytest.mark.parametrize("noise_table_size", [0, 20_000])
def test_the_ray_backend_gives_the_iterates_of_the_serial_one(cluster, noise_table_size):
    assert len(ray.nodes()) == 2
    cfg = OptimizerConfig(
        population=4, common_random_numbers=False, noise_table_size=noise_table_size
    )
    theta0 = np.ones(500, np.float32)
    serial = optimize(
        GradientFreeOptimizer(cfg), objectives.noisy_quadratic, theta0, 4, 3, SerialBackend()
    )
    with RayBackend(workers=2, address=cluster.address) as backend:
        # One actor per node: one reads this node's shared blocks, one the object store.
        assert sorted(backend.shares_memory) == [False, True]
        spread = optimize(
            GradientFreeOptimizer(cfg), objectives.noisy_quadratic, theta0, 4, 3, backend
        )
    assert np.array_equal(serial.theta, spread.theta)
    assert serial.best_value == spread.best_value


def test_actors_split_the_population_and_return_it_in_member_order(cluster):
    opt = GradientFreeOptimizer(OptimizerConfig(population=5))
    population, _ = opt.ask(opt.init(np.arange(7.0), seed=4))
    with RayBackend(workers=2, address=cluster.address) as backend:
        values = backend.evaluate(objectives.sphere, population)
    expected = [objectives.sphere(population.candidate(j)) for j in range(len(population))]
    assert values.tolist() == expected


def test_adaptation_rollouts_on_ray_drive_what_this_process_drives(cluster):
    """task=adapt's rollouts with evaluation.backend=ray: the population (and the centre) split
    over the cluster's two actors drives the episodes this process drives, member for member."""
    from tests.test_adapt import driven_here_and_on

    here, there = driven_here_and_on(
        lambda setup: RayBackend(workers=2, address=cluster.address, setup=setup), members=6
    )
    assert there == here
