"""Helpers for stage outputs shared by concurrent runs (sweep jobs building the same dataset)."""

from __future__ import annotations

import fcntl
import multiprocessing
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def stage_lock(directory: Path) -> Iterator[None]:
    """Hold an exclusive lock on `directory` (created if needed): the second process to ask
    waits, then finds the first one's output on disk instead of writing it again."""
    directory.mkdir(parents=True, exist_ok=True)
    with open(directory / ".lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def can_spawn_workers() -> bool:
    """False inside a joblib (loky) sweep worker: processes it spawns inherit the 'loky' start
    method, which a fresh interpreter does not know, and fail at start-up."""
    return multiprocessing.get_start_method(allow_none=True) != "loky"
