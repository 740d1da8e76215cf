"""Interrupts (Ctrl-C, SIGTERM) raised only where Python code can unwind them.

Python raises ``KeyboardInterrupt`` at the next bytecode of its main thread,
wherever that is. Three places cannot take it:

- Python code that C code calls back: HDF5 writes a store through a Python file
  object (``h5store._SpaceGuard``); an exception there unwinds through HDF5's C
  code, which then crashed the interpreter (SIGSEGV) or lost the interrupt, and
  the run went on to write its file.
- weak-reference callbacks (h5py frees its objects' identifiers through them,
  often), run from wherever an object dies: Python prints the exception there
  and goes on.
- a process pool starting a worker: interrupted between the worker's fork and
  its registration, the pool cannot end it, and the worker, left to start
  alone, fails with a traceback on the terminal.

While :func:`interrupts_outside_callbacks` is in force, a signal that arrives in
one of these (any frame on the stack) is sent again 10 ms later, until it lands
elsewhere. Modules register their own such code with :func:`defer_interrupts_in`.
"""

from __future__ import annotations

import _weakrefset
import concurrent.futures.process
import contextlib
import os
import signal
import threading
import weakref
from collections.abc import Iterable
from types import CodeType

__all__ = ["Terminated", "defer_interrupts_in", "interrupts_outside_callbacks"]


class Terminated(KeyboardInterrupt):
    """SIGTERM (a batch job cancelled, ``docker stop``, ``timeout``), raised as an
    interrupt where a command runs, so that the file being written is removed."""


_DEFERRED_CODES: set[CodeType] = {
    concurrent.futures.process.ProcessPoolExecutor._spawn_process.__code__
}
_DEFERRED_FILES = frozenset({weakref.__file__, _weakrefset.__file__})
_state: dict = {"depth": 0, "previous": {}, "raising": {}}


def defer_interrupts_in(codes: Iterable[CodeType]) -> None:
    """Register code (functions' ``__code__``) an interrupt must not be raised in."""
    _DEFERRED_CODES.update(codes)


def _raise_terminated(signum, frame):
    raise Terminated


def _handler(signum, frame) -> None:
    f = frame
    while f is not None:
        if f.f_code in _DEFERRED_CODES or f.f_code.co_filename in _DEFERRED_FILES:
            timer = threading.Timer(0.01, os.kill, (os.getpid(), signum))
            timer.daemon = True
            timer.start()
            return
        f = f.f_back
    _state["raising"][signum](signum, frame)


@contextlib.contextmanager
def interrupts_outside_callbacks(terminate: bool = False):
    """While the block runs, SIGINT is raised only outside the code named above.

    Every store is written so (``h5store.write_store``), and each vscreen command
    runs so, with ``terminate``: SIGTERM, which would end the process at once and
    leave its temporary file, raises :class:`Terminated` instead. Only in the main
    thread (the one that gets signals), and only where SIGINT raises
    ``KeyboardInterrupt`` and SIGTERM has its default action (neither where it is
    ignored, as SIGINT is in a background job). Blocks may nest.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if _state["depth"] == 0:
        raising = {}
        if callable(sigint := signal.getsignal(signal.SIGINT)):
            raising[signal.SIGINT] = sigint
        if terminate and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
            raising[signal.SIGTERM] = _raise_terminated
        _state["previous"] = {s: signal.getsignal(s) for s in raising}
        _state["raising"] = raising
        for s in raising:
            signal.signal(s, _handler)
    _state["depth"] += 1
    try:
        yield
    finally:
        _state["depth"] -= 1
        if _state["depth"] == 0:
            for s, previous in _state["previous"].items():
                signal.signal(s, previous)
            _state.update(previous={}, raising={})
