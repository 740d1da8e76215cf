"""The one place that decides how physics kernels are compiled.

Kernels take parameters as float64 arrays, never as module globals, so the
on-disk cache (``cache=True``) can never serve compiled constants that are out
of date. Setting ``NUMBA_DISABLE_JIT=1`` runs the same code as plain Python,
which is how the benchmark builds its uncompiled baseline.
"""

from numba import njit as _njit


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
