"""The gradient-free engine: ask/tell over a flat float32 parameter vector.

It knows nothing of driving or of torch modules, so it can be tested and benchmarked on plain
functions (see :mod:`gfpas.es.objectives`).
"""

from gfpas.es.backends import (
    EvaluationBackend,
    ProcessBackend,
    RayBackend,
    SerialBackend,
    make_backend,
)
from gfpas.es.checkpoint import Checkpointer
from gfpas.es.config import Estimator, FitnessShaping, Noise, OptimizerConfig, StepRule
from gfpas.es.engine import GradientFreeOptimizer, Population, StepInfo
from gfpas.es.loop import optimize
from gfpas.es.state import ESState

__all__ = [
    "Checkpointer",
    "ESState",
    "Estimator",
    "EvaluationBackend",
    "FitnessShaping",
    "GradientFreeOptimizer",
    "Noise",
    "OptimizerConfig",
    "Population",
    "ProcessBackend",
    "RayBackend",
    "SerialBackend",
    "StepInfo",
    "StepRule",
    "make_backend",
    "optimize",
]
