"""Pools of worker processes that die with the process that started them.

A spawned worker outlives a parent killed with SIGKILL (which runs no cleanup): it finishes
its shard or rollouts for no one, and holds the multiprocessing resource tracker open, which
exits only once every worker has. Each worker here asks the kernel for SIGKILL when its parent
dies (Linux's PR_SET_PDEATHSIG), or elsewhere watches for being orphaned.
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
from typing import Any

# From <linux/prctl.h>.
_PR_SET_PDEATHSIG = 1
# How often a worker without PR_SET_PDEATHSIG checks whether its parent is still there.
_WATCH_EVERY_S = 0.5


def worker_pool(
    workers: int, initializer: Callable[..., None] | None = None, initargs: tuple[Any, ...] = ()
) -> ProcessPoolExecutor:
    """A pool of `workers` spawned processes, each running `initializer(*initargs)` first, that
    die with this process however it ends."""
    return ProcessPoolExecutor(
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
