"""Atomic on-disk checkpoints of an :class:`ESState`, checked against their checksum."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from gfpas.checksums import read_checked, write_checked
from gfpas.es.state import ESState

_FILE = "es_state.npz"
# The prefix of the arrays in the file that are entries of ESState.extra.
_EXTRA = "extra."


class Checkpointer:
    """Keeps the latest state in `directory`, written every `every` iterations.

    A checkpoint is written to a temporary file and renamed into place, so a run killed while
    saving leaves the previous checkpoint intact; one damaged since is refused on load
    (:mod:`gfpas.checksums`).
    """

    def __init__(self, directory: str | Path, every: int = 1) -> None:
        if every < 1:
            raise ValueError(f"checkpoint every={every!r} is not allowed: must be >= 1")
        self.directory = Path(directory)
        self.every = every

    @property
    def path(self) -> Path:
        return self.directory / _FILE

    def due(self, state: ESState, final: bool = False) -> bool:
        return final or state.iteration % self.every == 0

    def save(self, state: ESState) -> None:
        extra_arrays = {k: v for k, v in state.extra.items() if isinstance(v, np.ndarray)}
        meta = {
            "iteration": state.iteration,
            "rng_state": state.rng_state,
            "best_value": state.best_value,
            "evaluations": state.evaluations,
            "step_scale": state.step_scale,
            "wall_time_s": state.wall_time_s,
            "extra": {k: v for k, v in state.extra.items() if k not in extra_arrays},
        }
        arrays = {"theta": state.theta, **{_EXTRA + k: v for k, v in extra_arrays.items()}}
        if state.adam_m is not None:
            arrays["adam_m"] = state.adam_m
            arrays["adam_v"] = state.adam_v
        buffer = io.BytesIO()
        np.savez(buffer, meta=np.array(json.dumps(meta)), **arrays)
        write_checked(self.path, buffer.getvalue())

    def load(self) -> ESState | None:
        if not self.path.exists():
            return None
        remedy = (
            f"delete it (or the state directory {self.directory}) to start over, or run with "
            "resume=false"
        )
        with np.load(io.BytesIO(read_checked(self.path, remedy)), allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            extra_arrays = {
                name.removeprefix(_EXTRA): data[name].copy()
                for name in data.files
                if name.startswith(_EXTRA)
            }
            return ESState(
                theta=data["theta"].copy(),
                rng_state=meta["rng_state"],
                iteration=meta["iteration"],
                adam_m=data["adam_m"].copy() if "adam_m" in data else None,
                adam_v=data["adam_v"].copy() if "adam_v" in data else None,
                best_value=meta["best_value"],
                evaluations=meta["evaluations"],
                # Checkpoints written before the step scale existed ran at 1.
                step_scale=meta.get("step_scale", 1.0),
                wall_time_s=meta["wall_time_s"],
                extra={**meta["extra"], **extra_arrays},
            )
