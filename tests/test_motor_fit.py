"""Tier 2: motor friction and switch times from the twin's measured speed profile."""

from __future__ import annotations

import dataclasses as dc
import json
from pathlib import Path

import h5py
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
