"""The one place that decides how physics kernels are compiled.

Kernels take parameters as float64 arrays, never as module globals, so the
on-disk cache (``cache=True``) can never serve compiled constants that are out
of date. Setting ``NUMBA_DISABLE_JIT=1`` runs the same code as plain Python,
which is how the benchmark builds its uncompiled baseline.
"""

import hashlib
import os
from pathlib import Path

from numba import njit as _njit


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
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sorted(here.glob("*.py"))))
    digest = digest.hexdigest()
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


_drop_stale_cache()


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
        return lambda f: _njit(**opts)(f)
    return _njit(**opts)(func)
