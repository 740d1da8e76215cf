"""The one place that decides how physics kernels are compiled.

Kernels take parameters as float64 arrays, never as module globals, so the
on-disk cache (``cache=True``) can never serve compiled constants that are out
of date. Setting ``NUMBA_DISABLE_JIT=1`` runs the same code as plain Python,
which is how the benchmark builds its uncompiled baseline.

numba keeps the kernels beside the sources (``__pycache__``), else in the user's
cache folder (``~/.cache/numba``), or in ``NUMBA_CACHE_DIR``; where none of these
can be written (a read-only install run by a user without a writable home, as a
container often runs), it refuses to compile a cached kernel at all. vscreen then
keeps them in a private folder of the temporary directory, or compiles without a
cache, with a warning (:func:`_fallback_cache`).
"""

import hashlib
import os
import shutil
import tempfile
import warnings
from pathlib import Path

from numba import config as _numba_config
from numba import njit as _njit

from vscreen.model.host import private_temp_folder


def _drop_stale_cache(here: Path = Path(__file__).parent) -> None:
    """Drop the on-disk kernels when any model source changed since they were written.

    numba recompiles a cached kernel when its own file changes, not when a helper
    it inlines from another file does: after an edit of ``dampers.py`` alone
    (a ``git pull`` into an editable install), the simulator's kernels in
    ``simulator.py`` would run the old damper code without a word. The sources'
    digest is kept beside the cache; a mismatch removes the kernels (numba then
    compiles once). A read-only install keeps its cache as installed.
    """
    cache = here / "__pycache__"
    digest = _sources_digest(here)
    stamp = cache / "numba-sources.sha256"
    try:
        if stamp.read_text() == digest:
            return
    except OSError:
        pass
    try:
        cache.mkdir(exist_ok=True)
        for f in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
            f.unlink(missing_ok=True)
        tmp = stamp.with_name(f"{stamp.name}.{os.getpid()}.tmp")
        tmp.write_text(digest)
        tmp.replace(stamp)
    except OSError:
        pass


def _sources_digest(here: Path = Path(__file__).parent) -> str:
    """SHA-256 of the model sources, which every kernel may inline from."""
    return hashlib.sha256(b"".join(p.read_bytes() for p in sorted(here.glob("*.py")))).hexdigest()


_drop_stale_cache()

_cache_state: dict[str, str] = {}
"""What :func:`_fallback_cache` decided, once per process: ``"dir"`` or ``"none"``."""


def _fallback_cache(tmp: Path | None = None, digest: str | None = None) -> Path | None:
    """A private temporary folder for numba's cache; ``None`` where none can be made.

    Called where numba has no writable cache location for the kernels. The folder
    (:func:`~vscreen.model.host.private_temp_folder`) is named after the model
    sources, ``numba-<digest>``, so an edited source never meets kernels compiled
    from the old one; the folders of other digests are removed.
    """
    digest = _sources_digest() if digest is None else digest
    here = private_temp_folder(f"numba-{digest[:16]}", tmp)
    if here is None:
        return None
    for old in here.parent.glob("numba-*"):
        if old != here:
            shutil.rmtree(old, ignore_errors=True)
    return here


def _compile_cached(func, opts: dict):
    """``njit(cache=True)`` with the fallbacks of :func:`_fallback_cache`."""
    state = _cache_state.get("state")
    if state == "none":
        return _njit(**{**opts, "cache": False})(func)
    try:
        return _njit(**opts)(func)
    except RuntimeError as exc:
        # numba's message where it has no cache location: "cannot cache function"
        if "cannot cache" not in str(exc) or state == "dir":
            raise
    fallback = _fallback_cache()
    if fallback is not None:
        _numba_config.CACHE_DIR = str(fallback)
        _cache_state["state"] = "dir"
        return _njit(**opts)(func)
    _cache_state["state"] = "none"
    warnings.warn(
        "vscreen: no writable folder for its compiled kernels (the install, the user's "
        f"cache folder and {tempfile.gettempdir()} are not); each run compiles them "
        "again (tens of seconds). Set NUMBA_CACHE_DIR to a writable folder.",
        RuntimeWarning,
        stacklevel=3,
    )
    return _njit(**{**opts, "cache": False})(func)


def njit(func=None, *, inline: bool = False, nrt: bool = True):
    """Compile ``func`` in nopython mode with the on-disk cache.

    ``inline=True`` inlines the function into its callers at numba-IR level:
    worth it for small helpers called in the integrator's inner loop, where
    passing a dozen arrays by value costs more than the work itself.
    ``nrt=False`` compiles without numba's reference counting, and the helpers
    it calls inherit that: only for kernels that allocate nothing, where the
    atomic increments on every array argument cost more than the physics.
    """
    opts = dict(cache=True, nogil=True, error_model="numpy")
    if not nrt:
        opts["_nrt"] = False
    if inline:
        opts["inline"] = "always"
    if func is None:
        return lambda f: _compile_cached(f, opts)
    return _compile_cached(func, opts)
