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


def _add_one(x):
    return x + 1.0


def test_the_fallback_kernel_cache_is_private_and_named_after_the_sources(tmp_path):
    from vscreen.model._jit import _fallback_cache

    first = _fallback_cache(tmp_path, "a" * 64)
    assert first == tmp_path / f"vscreen-{os.getuid()}" / ("numba-" + "a" * 16)
    assert first.stat().st_mode & 0o777 == 0o700 and first.parent.stat().st_mode & 0o777 == 0o700
    (first / "kernel.nbi").write_text("compiled")
    # edited sources get a folder of their own; the old kernels go
    second = _fallback_cache(tmp_path, "b" * 64)
    assert second.is_dir() and not first.exists()
    # numba loads pickled code from it: never from a folder another user can write
    first.parent.chmod(0o777)
    assert _fallback_cache(tmp_path, "b" * 64) is None


@pytest.mark.parametrize("writable_tmp", [True, False])
def test_kernels_compile_where_numba_has_no_cache_location(tmp_path, monkeypatch, writable_tmp):
    """A read-only install run by a user without a writable home (a container's
    user): numba finds no cache location and refuses ``cache=True`` ("cannot cache
    function ...: no locator available"), which crashed every command at import."""
    from numba import config

    from vscreen.model import _jit

    real = _jit._njit

    def no_location(**opts):
        def decorate(func):
            if opts.get("cache") and not config.CACHE_DIR:
                raise RuntimeError(f"cannot cache function {func.__name__!r}: no locator available")
            return real(**opts)(func)

        return decorate

    monkeypatch.setattr(_jit, "_njit", no_location)
    monkeypatch.setattr(_jit, "_cache_state", {})
    monkeypatch.setattr(config, "CACHE_DIR", "")
    monkeypatch.setattr(_jit.tempfile, "tempdir", str(tmp_path))
    if not writable_tmp:
        monkeypatch.setattr(_jit, "_fallback_cache", lambda: None)
        with pytest.warns(RuntimeWarning, match="NUMBA_CACHE_DIR"):
            kernel = _jit.njit(_add_one)
    else:
        kernel = _jit.njit(_add_one)
        assert config.CACHE_DIR.startswith(str(tmp_path / f"vscreen-{os.getuid()}" / "numba-"))
    assert kernel(1.0) == 2.0
    cached = list(tmp_path.rglob("*.nbi"))
    assert len(cached) == (1 if writable_tmp else 0)


def test_caches_move_to_private_folders_only_where_the_home_cannot_be_written(
    tmp_path, monkeypatch
):
    from vscreen.model import host

    monkeypatch.setattr(host.tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    home = tmp_path / "home"
    home.mkdir()
    assert host.caches_beside_an_unwritable_home({"HOME": str(home)}) == {}
    assert not (home / ".cache").exists()  # judged, not made
    # a home that cannot hold folders (a file here: root writes any folder)
    no_home = tmp_path / "not-a-folder"
    no_home.write_text("")
    env = {"HOME": str(no_home), "MPLCONFIGDIR": "/given"}
    private = tmp_path / "tmp" / f"vscreen-{os.getuid()}"
    assert host.caches_beside_an_unwritable_home(env) == {"XDG_CACHE_HOME": str(private / "cache")}
    assert env["MPLCONFIGDIR"] == "/given" and private.stat().st_mode & 0o777 == 0o700


def test_usable_cpus_follow_the_affinity_and_the_cgroup_quota(tmp_path, monkeypatch):
    """A Slurm job or taskset on a few CPUs of a large machine, a container run with
    ``--cpus``: the pools were sized by ``os.cpu_count()``, the whole machine."""
    from vscreen.model import host

    monkeypatch.setattr(host.os, "sched_getaffinity", lambda pid: {0, 1, 2, 3}, raising=False)
    assert host.usable_cpus(tmp_path) == 4  # no cgroup files: the affinity
    (tmp_path / "cpu.max").write_text("max 100000\n")
    assert host.usable_cpus(tmp_path) == 4
    (tmp_path / "cpu.max").write_text("150000 100000\n")  # --cpus 1.5
    assert host.usable_cpus(tmp_path) == 2
    (tmp_path / "cpu.max").unlink()
    v1 = tmp_path / "cpu,cpuacct"
    v1.mkdir()
    (v1 / "cpu.cfs_quota_us").write_text("-1\n")
    (v1 / "cpu.cfs_period_us").write_text("100000\n")
    assert host.usable_cpus(tmp_path) == 4
    (v1 / "cpu.cfs_quota_us").write_text("50000\n")
    assert host.usable_cpus(tmp_path) == 1
    monkeypatch.undo()  # and on this machine: what the process may run on
    assert 1 <= host.usable_cpus() <= (os.cpu_count() or 1)
