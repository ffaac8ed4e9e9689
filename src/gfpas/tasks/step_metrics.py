"""The engine's per-iteration metrics (`es/*`), named here for every task that runs the ES
loop (es_bench, adapt, search): the engine and the loops emit records, tasks name metrics."""

from __future__ import annotations

from gfpas.es.engine import StepInfo
from gfpas.es.state import ESState


def es_step_metrics(state: ESState, info: StepInfo) -> dict[str, float]:
    return {
        "es/mean_value": info.mean_value,
        "es/max_value": info.max_value,
        "es/best_value": info.best_value,
        "es/gradient_norm": info.gradient_norm,
        "es/step_size": info.step_size,
        "es/perturbation_size": info.perturbation_size,
        "es/evaluations": info.evaluations,
        "es/wall_time_s": state.wall_time_s,
    }
