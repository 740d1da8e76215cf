"""Local worker processes that do not outlive the command that started them.

A ``concurrent.futures.ProcessPoolExecutor`` worker waits on its call queue
forever once its parent is killed (SIGKILL, the OOM killer, a closed
terminal): measured, two workers of a killed ``vscreen identify`` were still
there half an hour later. Workers made here exit with the command: on Linux
the kernel sends them SIGKILL when their parent dies (``PR_SET_PDEATHSIG``); a
daemon thread also notices within a second that the command or their parent is
gone (elsewhere, it alone). They ignore SIGINT: a terminal's Ctrl-C reaches every
process of its group, and the command alone takes it and ends them
(:func:`process_pool`).

They start from a fork server where the platform has one, as Python 3.14 does by
default on Linux (their parent is then that server, which exits with the
command), and are spawned elsewhere: forking the command, whose BLAS and numba
threads run, may deadlock a child (Python 3.12 and later warn). It costs the
server's start: ``vscreen validate`` on the twin 12.9 -> 16.0 s (medians of 3);
``vscreen identify --target damper`` on the UTFSM campaign unchanged at 11 s, with
``--model auto`` 26.8 -> 28.7 s (one run each).

Each worker's BLAS runs one thread: the pool already fills the cores, and two
workers' least-squares fits (their Jacobians' QR and SVD) with two OpenBLAS
threads each on two cores took 2.7x as long as with one (measured: 180 s
against 67 s for ``vscreen identify --model auto`` on the UTFSM campaign).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import ctypes
import ctypes.util
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator

from vscreen.model.host import usable_cpus

__all__ = ["process_pool"]

_PR_SET_PDEATHSIG = 1


def _init_worker(main: int) -> None:
    from threadpoolctl import threadpool_limits

    # the command takes Ctrl-C and ends its workers; a spawned worker (macOS,
    # Windows) would print a traceback of its own
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threadpool_limits(limits=1)
    _die_with_parent(main)


def _alive(pid: int) -> bool:
    if os.name == "nt":  # there os.kill(pid, 0) terminates it; a spawned worker's parent is it
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


def _watch(parent: int, main: int) -> None:
    while True:
        if os.getppid() != parent or not _alive(main):
            os._exit(1)
        time.sleep(1.0)


def _die_with_parent(main: int) -> None:
    parent = os.getppid()  # the command, or the fork server
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        except OSError:
            pass
    # the command may have died before prctl took effect
    if not _alive(main):
        os._exit(1)
    threading.Thread(target=_watch, args=(parent, main), daemon=True).start()


def _context():
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    # the server imports what the workers run once; each worker is a fork of it
    ctx.set_forkserver_preload(["vscreen.pipeline.identify", "vscreen.pipeline.validate"])
    _start_forkserver()
    return ctx


def _start_forkserver() -> None:
    """Start the fork server (and the resource tracker) with SIGINT ignored.

    A terminal's Ctrl-C goes to its whole process group: the server, importing its
    preload for seconds, died with a traceback, the pool then failed (EOFError,
    click's "Aborted!"), and each worker printed a traceback of its own. SIGINT
    ignored stays ignored across exec, in the server and in the workers it forks:
    the command alone takes the interrupt, and ends them (:func:`process_pool`).
    """
    import multiprocessing.forkserver

    if threading.current_thread() is not threading.main_thread():
        multiprocessing.forkserver.ensure_running()
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        multiprocessing.forkserver.ensure_running()
    finally:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def process_pool(max_workers: int | None = None) -> Iterator[cf.ProcessPoolExecutor]:
    """A process pool whose workers exit when this process does (killed or not).

    ``max_workers`` defaults to the CPUs this process may use (:func:`usable_cpus`).
    Left by an exception (an interrupt: Ctrl-C, or a case's error), the pool drops
    the work not yet started and ends its workers at once (they compute, and only
    this process writes the store) instead of finishing the work first: an
    interrupted ``vscreen validate`` went on for 11 s on the twin.
    """
    pool = cf.ProcessPoolExecutor(
        max_workers=max_workers or usable_cpus(),
        mp_context=_context(),
        initializer=_init_worker,
        initargs=(os.getpid(),),
    )
    try:
        yield pool
    except BaseException:
        _stop(pool)
        raise
    pool.shutdown(wait=True)


def _stop(pool: cf.ProcessPoolExecutor) -> None:
    """Drop the pool's queued work and end its workers now."""
    workers = list((pool._processes or {}).values())  # shutdown forgets them
    if hasattr(pool, "terminate_workers"):  # Python 3.14
        pool.terminate_workers()
    else:
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in workers:
            with contextlib.suppress(ValueError, OSError):  # already closed or gone
                if proc.is_alive():
                    proc.terminate()
    # until they are gone: one still starting reads the pool's semaphores, which
    # this process removes as it exits (a traceback on the terminal)
    for proc in workers:
        with contextlib.suppress(ValueError, OSError, AssertionError):
            proc.join(1.0)
