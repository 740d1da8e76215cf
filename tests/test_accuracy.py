"""The compiled simulator against a tight-tolerance DOP853 reference of the same model."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from vscreen.model.params import ModelParams
from vscreen.model.reference import solve_reference
from vscreen.model.simulator import Scenario, simulate


@pytest.mark.slow
@pytest.mark.parametrize(
    ("control", "dalpha"), [("none", 0.0), ("1A", 0.0), ("semi", -0.75 * math.pi)]
)
def test_matches_dop853_reference(control, dalpha):
    sc = Scenario(control=control, dalpha=dalpha, t_nominal=1.0, t_rundown_max=2.0)
    p = ModelParams()
    res = simulate(p, sc)
    _, ref, _ = solve_reference(p, sc, float(res.t[-1]))
    d = res.X[:, :2] - ref[:, :2]
    scale = ref[:, :2] - ref[0, :2]
    rel = math.sqrt(np.mean(np.sum(d**2, axis=1)) / np.mean(np.sum(scale**2, axis=1)))
    assert rel <= 1e-4
    # the Bouc-Wen forces agree too, not only the displacements they produce
    if control != "none":
        f_ref = -p.damper.ub.gamma * ref[:, 12] - p.damper.ub.c * res.piston[:, 0, 1]
        f = res.damper_force[:, 0, 3]
        assert np.sqrt(np.mean((f - f_ref) ** 2)) <= 1e-3 * np.abs(f_ref).max()


def test_reference_rhs_runs_as_plain_python():
    """benchmarks/simulate.py's baseline runs the reference right-hand side with
    ``NUMBA_DISABLE_JIT=1``, where numba's missing bounds checks no longer hide an
    index past an array (it once handed the damper forces 8 of their 16 states)."""
    code = (
        "import numpy as np;"
        "from vscreen.model import screen as S;"
        "from vscreen.model.params import ModelParams;"
        "from vscreen.model.reference import ode_rhs;"
        "from vscreen.model.simulator import CONTROL_MODES;"
        "p = ModelParams(); P = S.pack(p);"
        "y = np.concatenate([S.static_equilibrium(p), np.zeros(8)]); y[7] = 120.0;"
        "dy = np.empty(16);"
        "[ode_rhs(P, y, True, CONTROL_MODES.index(m), -2.356, dy) for m in CONTROL_MODES];"
        "assert np.isfinite(dy).all(); print('ok')"
    )
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]


def test_kernel_cache_is_dropped_when_any_model_source_changes(tmp_path):
    # numba only checks a kernel's own file: a helper edited in another file must
    # not leave the old compiled code on disk
    from vscreen.model._jit import _drop_stale_cache

    (tmp_path / "dampers.py").write_text("A = 1\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    kernel = cache / "simulator._step-1.py311.nbi"
    kernel.write_text("compiled")
    _drop_stale_cache(tmp_path)  # no digest yet: dropped
    assert not kernel.exists()
    kernel.write_text("compiled")
    _drop_stale_cache(tmp_path)  # sources unchanged: kept
    assert kernel.exists()
    (tmp_path / "dampers.py").write_text("A = 2\n")
    _drop_stale_cache(tmp_path)
    assert not kernel.exists() and (cache / "numba-sources.sha256").is_file()
