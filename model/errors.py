"""The project's own error types: mistakes a user can fix, each with a message that says how.

The command line turns these (and only these, with the operating system's
errors about files and disks) into one line on stderr and exit code 2; any
other exception is a bug and keeps its traceback.
"""

from __future__ import annotations

__all__ = [
    "MissingDependencyError",
    "ResourceError",
    "SimulationError",
    "VscreenError",
    "quote",
    "quote_list",
]


class VscreenError(Exception):
    """Base of every error a user can fix; the message names the file, key or option."""


class MissingDependencyError(VscreenError, ImportError):
    """An optional dependency is needed for what was asked; the message says how to install it."""


class ResourceError(VscreenError, MemoryError):
    """What was asked would not fit in this machine's memory; the message gives the figures."""


class SimulationError(VscreenError, ArithmeticError):
    """The integration failed (diverged); the message says when and what to change."""


def available_memory() -> float:
    """Memory available to a new allocation [bytes] (Linux MemAvailable; else 8 GB)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    return 8e9


def quote(text, limit: int = 24) -> str:
    """A user's value in a message: repr'd, at most ``limit`` characters, marked when cut.

    Messages quote a short token, never a whole line of a file that may hold
    something else.
    """
    if not isinstance(text, str):
        r = repr(text)
        return r if len(r) <= limit else r[:limit] + "..."
    return repr(text) if len(text) <= limit else repr(text[:limit]) + "..."


def quote_list(items, limit: int = 8) -> str:
    """Names from a file in a message: each :func:`quote`-d, at most ``limit`` of them."""
    items = list(items)
    shown = ", ".join(quote(x) for x in items[:limit])
    return shown + (f", ... ({len(items)} in all)" if len(items) > limit else "")
