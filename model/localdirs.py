"""Private folders of the temporary directory, where a user's own cannot be written.

A read-only install run by a user whose home cannot be written (a container's
user, a service account) has nowhere for numba's compiled kernels, matplotlib's
font cache or fontconfig's: numba then refuses to compile a cached kernel, and
matplotlib and fontconfig complain on every run. These folders stand in.
"""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path


def _private(path: Path) -> bool:
    """Whether ``path`` is a real folder of this user that no one else can write."""
    try:
        st = os.lstat(path)
    except OSError:
        return False
    uid = os.getuid() if hasattr(os, "getuid") else st.st_uid
    return (
        stat.S_ISDIR(st.st_mode)
        and st.st_uid == uid
        and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)
    )


def writable(path: Path) -> bool:
    """Whether a file can be made in ``path``, or ``path`` made where it is missing.

    Nothing is created: a missing folder is judged by its nearest existing parent.
    """
    while not path.exists():
        if path.parent == path:
            return False
        path = path.parent
    if not path.is_dir():
        return False
    try:
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError:
        return False
    return True


def private_temp_folder(name: str, tmp: Path | None = None) -> Path | None:
    """``<tmp>/vscreen-<uid>/<name>``, made for this user alone; ``None`` where it cannot be.

    The parent is made with mode 0700 and refused where another user owns it or
    can write it: a cache there holds code that is loaded (numba's kernels are
    pickles).
    """
    tmp = Path(tempfile.gettempdir()) if tmp is None else tmp
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    root = tmp / f"vscreen-{uid}"
    try:
        root.mkdir(mode=0o700, exist_ok=True)
    except OSError:
        return None
    if not _private(root):
        return None
    here = root / name
    try:
        here.mkdir(mode=0o700, exist_ok=True)
    except OSError:
        return None
    return here if writable(here) else None


def caches_beside_an_unwritable_home(environ: dict | None = None) -> dict[str, str]:
    """Point the caches at private temporary folders where the home's cannot be written.

    Sets ``XDG_CACHE_HOME`` (numba's user-wide kernels, fontconfig's cache) and
    ``MPLCONFIGDIR`` (matplotlib's configuration and font cache) where they are
    unset and their default folders under the home cannot be written; else leaves
    ``environ`` (``os.environ`` by default) as it is. Returns what it set. For a
    command's process: its workers inherit the settings.
    """
    environ = os.environ if environ is None else environ
    home = Path(environ.get("HOME") or Path.home())
    config = Path(environ.get("XDG_CONFIG_HOME") or home / ".config")
    wanted = {
        "XDG_CACHE_HOME": (home / ".cache", "cache"),
        "MPLCONFIGDIR": (config / "matplotlib", "matplotlib"),
    }
    set_ = {}
    for var, (default, name) in wanted.items():
        if environ.get(var) or writable(default):
            continue
        folder = private_temp_folder(name)
        if folder is not None:
            environ[var] = set_[var] = str(folder)
    return set_
