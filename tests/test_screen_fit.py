"""Tier 2: suspension and motor parameters recovered from the twin's run-down."""

from __future__ import annotations

import dataclasses as dc
import json
from pathlib import Path

import h5py
import pytest

from vscreen.identification.screen_fit import fit_screen, fitted_value
from vscreen.model.params import ModelParams
from vscreen.model.simulator import Scenario, simulate, steady_state
from vscreen.pipeline.ingest import run_ingest
from vscreen.pipeline.twin import write_twin

TWIN = Path(__file__).resolve().parents[1] / "sample_data" / "twin"
# the tolerances; c_phi like the other dampings; f_phi (dry friction, the
# least determined: about 15 % standard error per run) within twice that
TOL = {
    "k_sx": 0.03,
    "k_sz": 0.03,
    "c_xs": 0.15,
    "c_zs": 0.15,
    "c_phi": 0.15,
    "f_phi": 0.30,
    "f_alpha_m": 0.05,
}
FREE = ("k_sx", "k_sz", "c_xs", "c_zs", "c_phi", "f_phi")


@pytest.fixture(scope="module")
def run1(tmp_path_factory):
    path = tmp_path_factory.mktemp("s") / "twin.h5"
    run_ingest(TWIN, path)
    with h5py.File(path, "r") as h5:
        g = h5["screen_runs/run1"]
        data = {
            k: g[v][...]
            for k, v in (
                ("t", "raw/time"),
                ("ax", "averaged/acc_x"),
                ("az", "averaged/acc_z"),
            )
        }
        data["sensors"] = [
            (*sg.attrs["position_m"], sg["x"][...], sg["z"][...]) for sg in g["sensors"].values()
        ]
        data["summary"] = json.loads(g.attrs["summary_json"])
        data["declared"] = (float(g.attrs["motor_on_s"]), float(g.attrs["motor_off_s"]))
    with h5py.File(TWIN / "truth" / "truth.h5", "r") as h5:
        data["truth"] = tuple(float(h5["screen_runs/run1"].attrs[k]) for k in ("t_on_s", "t_off_s"))
    return data


def _fit(start: ModelParams, run: dict, **options):
    """fit_screen on one ingested twin run (the ``run1`` fixture's arrays)."""
    args = (run["t"], run["ax"], run["az"], run["sensors"], tuple(run["summary"]["window_s"]))
    return fit_screen(start, *args, **options)


@pytest.mark.slow
@pytest.mark.parametrize("factor", [0.7, 1.3])
def test_recovers_suspension_and_motor(run1, factor):
    true = ModelParams()
    s = true.screen
    start = dc.replace(
        true,
        screen=dc.replace(s, **{k: factor * getattr(s, k) for k in FREE}),
        motor=dc.replace(true.motor, f_alpha_m=factor * true.motor.f_alpha_m),
    )
    fit = _fit(start, run1)
    truth = {
        **{k: getattr(s, k) for k in FREE},
        "f_alpha_m": true.motor.f_alpha_m,
    }
    for name, tol in TOL.items():
        assert fit.values[name] == pytest.approx(truth[name], rel=tol), name
        assert fit.parameters[name].stderr > 0
    # the identified model reproduces the measured nominal amplitude
    ss = steady_state(simulate(fit.params, Scenario(kind="nominal", t_nominal=6.0)))
    assert ss.amplitude_x_mm == pytest.approx(run1["summary"]["amplitude_x_mm"], rel=0.03)
    assert ss.amplitude_z_mm == pytest.approx(run1["summary"]["amplitude_z_mm"], rel=0.03)


@pytest.mark.slow
def test_declared_switch_times_are_used(run1):
    """The manifest's motor times reach the fit, to the exciter turn (issue 12): within
    5 ms of the twin's truth, from a structure 30 % off."""
    true = ModelParams()
    s = true.screen
    start = dc.replace(true, screen=dc.replace(s, **{k: 1.3 * getattr(s, k) for k in FREE}))
    assert run1["declared"] == pytest.approx(run1["truth"], abs=1e-6)
    fit = _fit(start, run1, switch=run1["declared"])
    assert fit.t_on == pytest.approx(run1["truth"][0], abs=5e-3)
    assert fit.t_off == pytest.approx(run1["truth"][1], abs=5e-3)
    for name in ("k_sx", "k_sz"):
        assert fit.values[name] == pytest.approx(getattr(s, name), rel=TOL[name]), name


@pytest.mark.slow
def test_a_screen_unlike_table1_from_table1_starts(tmp_path):
    """A heavier riddle on a stiffer horizontal and softer vertical suspension, other
    damping and friction (its x mode above its z and pitch modes, unlike Table 1's),
    written by ``write_twin(params=...)`` with its machine in the manifest; identified
    from Table 1's suspension: issue 12's tolerances, switch times within 5 ms (run3's
    are not declared)."""
    from vscreen.pipeline.identify import identify_screen

    t1 = ModelParams()
    truth = dc.replace(
        t1,
        screen=dc.replace(
            t1.screen, m_s=140.0, I_s=19.0, k_sx=70000.0, k_sz=40000.0, c_xs=1100.0,
            c_zs=600.0, c_phi=45.0, f_phi=2.0,
        ),
        motor=dc.replace(t1.motor, f_alpha_m=3.0),
    )  # fmt: skip
    write_twin(tmp_path / "raw", seed=7, params=truth)
    store = tmp_path / "c.h5"
    run_ingest(tmp_path / "raw", store)
    res = identify_screen(store)  # the store's machine; Table 1's suspension as start
    tol = {"k_sx": 0.01, "k_sz": 0.01, "c_xs": 0.05, "c_zs": 0.05, "c_phi": 0.10}
    tol |= {"f_phi": 0.15, "f_alpha_m": 0.02}
    for name, rel in tol.items():
        assert res.parameters[name].value == pytest.approx(fitted_value(truth, name), rel=rel)
    with h5py.File(tmp_path / "raw" / "truth" / "truth.h5", "r") as h5:
        for name, fit in res.runs.items():
            g = h5[f"screen_runs/{name}"].attrs
            assert fit.t_on == pytest.approx(g["t_on_s"], abs=5e-3), name
            assert fit.t_off == pytest.approx(g["t_off_s"], abs=5e-3), name
