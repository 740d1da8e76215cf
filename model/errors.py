"""The project's own error types: mistakes a user can fix, each with a message that says how.

The command line turns these (and only these, with the operating system's
errors about files and disks) into one line on stderr and exit code 2; any
other exception is a bug and keeps its traceback.
"""

from __future__ import annotations

__all__ = ["MissingDependencyError", "VscreenError", "quote"]


class VscreenError(Exception):
    """Base of every error a user can fix; the message names the file, key or option."""


class MissingDependencyError(VscreenError, ImportError):
    """An optional dependency is needed for what was asked; the message says how to install it."""


def quote(text, limit: int = 24) -> str:
    """A user's value in a message: repr'd, at most ``limit`` characters, marked when cut.

    Messages quote a short token, never a whole line of a file that may hold
    something else.
    """
    if not isinstance(text, str):
        r = repr(text)
        return r if len(r) <= limit else r[:limit] + "..."
    return repr(text) if len(text) <= limit else repr(text[:limit]) + "..."
