"""Tier 2: motor friction and switch times from the twin's measured speed profile."""

from __future__ import annotations

import dataclasses as dc
import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from vscreen.identification.motor_fit import exciter_speed, fit_motor_friction
from vscreen.model.params import ModelParams
from vscreen.pipeline.ingest import run_ingest

TWIN = Path(__file__).resolve().parents[1] / "sample_data" / "twin"


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    path = tmp_path_factory.mktemp("m") / "twin.h5"
    run_ingest(TWIN, path)
    return path


@pytest.mark.parametrize("start", [0.7, 1.3])
def test_motor_friction_and_switch_times(store, start):
    p = ModelParams()
    p = dc.replace(p, motor=dc.replace(p.motor, f_alpha_m=start * p.motor.f_alpha_m))
    with h5py.File(store, "r") as h5, h5py.File(TWIN / "truth" / "truth.h5", "r") as truth:
        for name in ("run1", "run3"):  # run3's manifest has no motor times
            g = h5[f"screen_runs/{name}"]
            f, ok = exciter_speed(
                g["averaged/acc_x"][...], g["averaged/acc_z"][...], g.attrs["sample_rate_hz"]
            )
            window = tuple(json.loads(g.attrs["summary_json"])["window_s"])
            fit = fit_motor_friction(p, g["raw/time"][...], f, ok, window)
            tr = truth[f"screen_runs/{name}"].attrs
            assert fit.f_alpha_m == pytest.approx(ModelParams().motor.f_alpha_m, rel=0.05)
            assert 0 < fit.f_alpha_m_stderr < 0.05 * fit.f_alpha_m
            assert fit.t_off == pytest.approx(tr["t_off_s"], abs=0.02)
            assert fit.t_on == pytest.approx(tr["t_on_s"], abs=0.1)


def _run_down(ring_below: float | None = None, spike_at: float | None = None):
    """A speed estimate [Hz] at 1 kHz: 20 Hz, switched off at 1 s, falling 5 Hz/s;
    below ``ring_below`` the riddle's ringing (a 6-9 Hz wander), at ``spike_at`` a
    10 g impact's disturbance of the estimate (-0.6 Hz, then +0.6 Hz, over 0.11 s:
    one added to the twin's accelerations at 12 Hz)."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 6.0, 1e-3)
    f = np.where(t < 1.0, 20.0, 20.0 - 5.0 * (t - 1.0))
    if ring_below is not None:
        ring = f < ring_below
        f = np.where(ring, 7.5 + 1.5 * np.sin(2 * np.pi * 3.0 * t + rng.uniform(0, 6)), f)
    if spike_at is not None:
        f = f - 0.6 * ((t > spike_at) & (t < spike_at + 0.055))
        f = f + 0.6 * ((t >= spike_at + 0.055) & (t < spike_at + 0.11))
    return t, np.clip(f, 0.0, None), np.ones_like(t, bool)


def test_the_run_down_is_trusted_above_where_the_ringing_takes_over():
    """Tier 3: a steady fall is trusted down to 7 Hz; once the estimate reads the
    riddle's ringing (below 10 Hz here) only above 1.1 times the speed 0.2 s before
    it breaks; a material impact's short disturbance does not end it."""
    from vscreen.identification.motor_fit import FLOOR_HZ, reliable_floor

    assert reliable_floor(*_run_down(), 1.0) == FLOOR_HZ
    assert reliable_floor(*_run_down(spike_at=3.0), 1.0) == FLOOR_HZ
    # the fall reaches 10 Hz at 3 s; trusted to 2.8 s (11 Hz), matched above 12.1 Hz
    assert reliable_floor(*_run_down(ring_below=10.0), 1.0) == pytest.approx(12.1, abs=0.3)


def test_the_switch_off_line_stops_where_the_estimate_stops_being_the_exciters():
    """Tier 3: a 12.3 Hz screen switched off at 1 s, falling 3.7 Hz/s, whose estimate
    bends below 9.5 Hz (a mode's passage loads the exciter, then the riddle rings):
    the line from 1 to 6 Hz below nominal reaches into the bend and times the
    switch-off 0.15 s late; stopped at the floor it is exact."""
    from vscreen.identification.motor_fit import switch_times

    t = np.arange(0.0, 5.0, 2e-3)
    f = np.where(t < 1.0, 12.3, 12.3 - 3.7 * (t - 1.0))
    f = np.where(f < 9.5, f - 0.8 * (9.5 - f), f)
    ok = f > 0.5
    assert abs(switch_times(t, f, ok, (0.2, 0.9))[1] - 1.0) > 0.1
    assert switch_times(t, f, ok, (0.2, 0.9), floor=9.6)[1] == pytest.approx(1.0, abs=2e-3)
