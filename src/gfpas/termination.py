"""SIGTERM and SIGINT as exceptions raised where they do no harm, so that a run stopped by
`kill` (or a scheduler, or systemd) or by Ctrl-C ends with its MLflow run KILLED, its state
flushed and a non-zero exit."""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

# How long a signal that arrived inside the store's code waits before it is tried again.
RETRY_S = 0.02
# Code a signal must not cut short: an MLflow call interrupted half-way through a query of a
# sqlite store leaves the query's statement open, holding the database's lock, and marking
# the run KILLED then fails with "database is locked" (seen here, with end_run).
_STORE_PACKAGES = ("mlflow", "sqlalchemy", "alembic")


class Terminated(BaseException):
    """The process received SIGTERM. A BaseException, as KeyboardInterrupt is, so that no
    `except Exception` on the way up swallows it and carries on."""


def _in_store_code(frame: FrameType | None) -> bool:
    # Only packages already imported can be running; none are imported here for the check.
    roots = tuple(
        os.path.dirname(module.__file__) + os.sep
        for name in _STORE_PACKAGES
        if (module := sys.modules.get(name)) is not None and module.__file__
    )
    while frame is not None:
        if roots and frame.f_code.co_filename.startswith(roots):
            return True
        frame = frame.f_back
    return False


@contextmanager
def signals_raise() -> Iterator[None]:
    """Within the block, SIGTERM raises Terminated and SIGINT KeyboardInterrupt in the main
    thread, once it is outside MLflow's code (:data:`_STORE_PACKAGES`): a signal that arrives
    inside is delivered again every RETRY_S until it is not. Without this, SIGTERM would end
    the process at once, leaving its run RUNNING and no `finally` run.

    Outside the main thread (where no handler can be installed) the block runs unchanged.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    raised = threading.Event()

    def handle(signum: int, frame: FrameType | None) -> None:
        if raised.is_set():
            return  # a delivery retried after the exception was raised
        if _in_store_code(frame):
            threading.Timer(RETRY_S, os.kill, (os.getpid(), signum)).start()
            return
        raised.set()
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise Terminated(f"received {signal.Signals(signum).name}")

    previous = {sig: signal.signal(sig, handle) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
