from __future__ import annotations

import numpy as np

from gfpas.es import (
    GradientFreeOptimizer,
    OptimizerConfig,
    ProcessBackend,
    SerialBackend,
    objectives,
    optimize,
)


def test_process_backend_gives_the_same_result_as_serial():
    cfg = OptimizerConfig(population=4, common_random_numbers=False)
    theta0 = np.ones(200, np.float32)
    serial = optimize(
        GradientFreeOptimizer(cfg), objectives.noisy_quadratic, theta0, 5, 3, SerialBackend()
    )
    with ProcessBackend(workers=2) as backend:
        parallel = optimize(
            GradientFreeOptimizer(cfg), objectives.noisy_quadratic, theta0, 5, 3, backend
        )
    assert np.array_equal(serial.theta, parallel.theta)
    assert serial.best_value == parallel.best_value


def test_process_backend_returns_values_in_member_order():
    opt = GradientFreeOptimizer(OptimizerConfig(population=3))
    population, _ = opt.ask(opt.init(np.arange(6.0), seed=1))
    with ProcessBackend(workers=2) as backend:
        values = backend.evaluate(objectives.sphere, population)
    expected = [objectives.sphere(population.candidate(j)) for j in range(len(population))]
    assert values.tolist() == expected
