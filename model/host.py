"""What the machine lets vscreen use: its CPUs, and folders it can write.

A batch job or a container may run vscreen on fewer CPUs than the machine has
(Slurm's and taskset's CPU affinity, a container's CPU quota): a pool sized by
``os.cpu_count()`` then runs many times more workers than CPUs, each with its
memory. :func:`usable_cpus` counts what this process may use.

A read-only install run by a user whose home cannot be written (a container's
user, a service account) has nowhere for numba's compiled kernels, matplotlib's
font cache or fontconfig's: numba then refuses to compile a cached kernel, and
matplotlib and fontconfig complain on every run. Private folders of the
temporary directory stand in.
"""

from __future__ import annotations

import math
import os
import stat
import tempfile
from pathlib import Path


def _cgroup_quota(root: Path = Path("/sys/fs/cgroup")) -> float | None:
    """The CPUs a cgroup's quota allows (a container's ``--cpus``); ``None`` if unlimited."""
    try:  # cgroup v2: "max 100000" or "<quota> <period>" [us]
        quota, period = (root / "cpu.max").read_text().split()[:2]
        return None if quota == "max" else int(quota) / int(period)
    except (OSError, ValueError):
        pass
    for folder in ("cpu", "cpu,cpuacct"):  # cgroup v1: quota -1 is unlimited
        try:
            quota = int((root / folder / "cpu.cfs_quota_us").read_text())
            period = int((root / folder / "cpu.cfs_period_us").read_text())
        except (OSError, ValueError):
            continue
        return None if quota <= 0 or period <= 0 else quota / period
    return None


def usable_cpus(root: Path = Path("/sys/fs/cgroup")) -> int:
    """The CPUs this process may run on: its affinity, within its cgroup's quota; at least 1."""
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on macOS and Windows
        n = os.cpu_count() or 1
    quota = _cgroup_quota(root)
    if quota is not None:
        n = min(n, math.ceil(quota))
    return max(1, n)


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
