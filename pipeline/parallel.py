"""Independent jobs in forked worker processes, results in input order.

Used for the closed loops a stage runs side by side (one per MPC model, one per push impulse):
each job builds its own plant and controller, so the results do not depend on the worker count.
A worker dies with the process that started it (Linux: ``PR_SET_PDEATHSIG``; elsewhere a thread
that watches the parent's pid), so a killed stage leaves nothing computing on.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Callable, Iterable, TypeVar

from pipeline.progress import progress_bar

T = TypeVar("T")
R = TypeVar("R")

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def die_with_parent(parent: int) -> None:
    """Worker initialiser: SIGKILL this process when ``parent`` exits."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    else:
        def watch():
            while os.getppid() == parent:
                time.sleep(0.5)
            os._exit(1)

        threading.Thread(target=watch, daemon=True).start()
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)


def forked_map(fn: Callable[[T], R], jobs: Iterable[T], workers: int, progress: str | None = None) -> list[R]:
    """``[fn(job) for job in jobs]``, in up to ``workers`` forked processes (in this process when
    ``workers`` ≤ 1, for one job, or where fork is unavailable). ``fn`` must be a module-level
    function; jobs and results cross the process boundary by pickle. ``progress``: the label of a
    bar counting finished jobs (on a terminal only, :func:`pipeline.progress.progress_bar`)."""
    jobs = list(jobs)
    workers = min(workers, len(jobs), os.cpu_count() or 1)
    with progress_bar(len(jobs), progress) as bar:
        if workers <= 1 or "fork" not in multiprocessing.get_all_start_methods():
            results = []
            for job in jobs:
                results.append(fn(job))
                bar.update()
            return results
        sys.stdout.flush()
        sys.stderr.flush()
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("fork"),
                                 initializer=die_with_parent, initargs=(os.getpid(),)) as pool:
            futures = [pool.submit(fn, job) for job in jobs]
            for _ in as_completed(futures):
                bar.update()
            return [f.result() for f in futures]  # the first failed job's error, in job order
