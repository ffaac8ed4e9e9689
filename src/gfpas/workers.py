"""Pools of worker processes that die with the process that started them.

A spawned worker outlives a parent killed with SIGKILL (which runs no cleanup): it finishes
its shard or rollouts for no one, and holds the multiprocessing resource tracker open, which
exits only once every worker has. Each worker here asks the kernel for SIGKILL when its parent
dies (Linux's PR_SET_PDEATHSIG), or elsewhere watches for being orphaned.

A pool left by an exception (SIGTERM, Ctrl-C, an error) kills its workers at once rather than
waiting for the work in flight, whose results no one will read: a search's child training
takes minutes, and a SIGTERM'd search used to sit out the two in flight before it ended.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from types import TracebackType
from typing import Any

# From <linux/prctl.h>.
_PR_SET_PDEATHSIG = 1
# How often a worker without PR_SET_PDEATHSIG checks whether its parent is still there.
_WATCH_EVERY_S = 0.5


class WorkerPool(ProcessPoolExecutor):
    """A ProcessPoolExecutor that, left by an exception, stops its workers (:meth:`stop`)
    instead of waiting for them to finish."""

    def stop(self) -> None:
        """Kill every worker now, cancel the work not started, and wait only for the pool's
        own threads. The futures in flight fail (BrokenProcessPool)."""
        # SIGKILL, not SIGTERM: a worker inside Lightning's fit has Lightning's SIGTERM handler,
        # which only stops the training at its next batch and lets the worker take the next
        # task. Python 3.14 has kill_workers(); until then the pool's processes are reached
        # through the attribute it keeps them in (None once the pool has shut down).
        for process in list((self._processes or {}).values()):
            process.kill()
        self.shutdown(wait=True, cancel_futures=True)

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> bool | None:
        if exc_type is not None:
            self.stop()
        return super().__exit__(exc_type, exc, traceback)


def worker_pool(
    workers: int, initializer: Callable[..., None] | None = None, initargs: tuple[Any, ...] = ()
) -> WorkerPool:
    """A pool of `workers` spawned processes, each running `initializer(*initargs)` first, that
    die with this process however it ends."""
    return WorkerPool(
        workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_start_worker,
        initargs=(os.getpid(), initializer, initargs),
    )


def _start_worker(
    parent: int, initializer: Callable[..., None] | None, initargs: tuple[Any, ...]
) -> None:
    die_with_parent(parent)
    if initializer is not None:
        initializer(*initargs)


def die_with_parent(parent: int) -> None:
    """End this process when process `parent`, which started it, ends."""
    if sys.platform.startswith("linux"):
        # Strictly, the signal comes when the thread that started this process ends: a pool
        # spawns its workers from the thread that submits (without max_tasks_per_child), and
        # gfpas submits from the thread that runs the task.
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    else:
        threading.Thread(target=_exit_when_orphaned, args=(parent,), daemon=True).start()
    # A parent that died while this process started (before the request) sends no signal.
    if os.getppid() != parent:
        os._exit(1)


def _exit_when_orphaned(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(_WATCH_EVERY_S)
    os._exit(1)
