"""Local worker processes that do not outlive the command that started them.

A ``concurrent.futures.ProcessPoolExecutor`` worker waits on its call queue
forever once its parent is killed (SIGKILL, the OOM killer, a closed
terminal): measured, two workers of a killed ``vscreen identify`` were still
there half an hour later. Workers made here exit with their parent: on Linux
the kernel sends them SIGKILL when it dies (``PR_SET_PDEATHSIG``); elsewhere a
daemon thread notices the parent is gone within a second.

Each worker's BLAS runs one thread: the pool already fills the cores, and two
workers' least-squares fits (their Jacobians' QR and SVD) with two OpenBLAS
threads each on two cores took 2.7x as long as with one (measured: 180 s
against 67 s for ``vscreen identify --model auto`` on the UTFSM campaign).
"""

from __future__ import annotations

import concurrent.futures as cf
import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

__all__ = ["process_pool"]

_PR_SET_PDEATHSIG = 1


def _watch(parent: int) -> None:
    while True:
        if os.getppid() != parent:
            os._exit(1)
        time.sleep(1.0)


def _init_worker(parent: int) -> None:
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)
    _die_with_parent(parent)


def _die_with_parent(parent: int) -> None:
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        except OSError:
            pass
    # the parent may have died before prctl took effect; and for other systems
    if os.getppid() != parent:
        os._exit(1)
    threading.Thread(target=_watch, args=(parent,), daemon=True).start()


def process_pool(max_workers: int | None = None) -> cf.ProcessPoolExecutor:
    """A process pool whose workers exit when this process does (killed or not)."""
    return cf.ProcessPoolExecutor(
        max_workers=max_workers or os.cpu_count() or 1,
        initializer=_init_worker,
        initargs=(os.getpid(),),
    )
