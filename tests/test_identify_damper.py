"""Damper identification: recovery on the twin (tier 2), the real records, bad stores."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from vscreen.model.boucwen import dissipative_domain, invariants, model_at_current
from vscreen.model.params import ModelParams
from vscreen.pipeline.h5store import StoreError
from vscreen.pipeline.identify import identify_damper
from vscreen.pipeline.ingest import run_ingest
from vscreen.pipeline.predict import predict_damper

SAMPLE = Path(__file__).resolve().parents[1] / "sample_data"
FIT_PARAMETER_FIELDS = {
    "name",
    "value",
    "stderr",
    "unit",
    "lower",
    "upper",
    "initial",
    "at_bound",
    "determined",
    "case_stderr",
}
"""What every identified parameter's JSON record carries (issue 9; case_stderr null where
no leave-one-case-out refits were made)."""
KEYS = {
    "hysteretic_force": "hysteretic_force_n",
    "yield_displacement": "yield_displacement_m",
    "shape": "shape",
    "viscous": "viscous_ns_per_m",
}


@pytest.fixture(scope="module")
def twin_fit(tmp_path_factory):
    store = tmp_path_factory.mktemp("id") / "twin.h5"
    run_ingest(SAMPLE / "twin", store)
    return identify_damper(store), store


def test_twin_invariants_recovered(twin_fit):
    res, _ = twin_fit
    truth = {0.0: ModelParams().damper.lb, 1.0: ModelParams().damper.ub}
    assert [f.current_a for f in res.fits] == [0.0, 1.0]
    for f in res.fits:
        inv = invariants(truth[f.current_a])
        for name, key in KEYS.items():
            p = f.parameters[name]
            assert p.determined, (f.current_a, name)
            assert p.value == pytest.approx(inv[key], rel=0.05), (f.current_a, name)
    # Table 1's 0 A model yields over 23 um, a tenth of a sample at the 20 Hz case's peak
    # speed, but over about five samples after each reversal of the 1.5 Hz case
    assert not any("yield displacement" in w for w in res.warnings)
    # a model damper's force does not change from period to period
    assert not any("not in a steady state" in w for w in res.warnings)
    assert max(abs(d) for lv in res.force_fade.values() for d in lv.values()) < 0.005
    # one damper model behind every record: they agree to the sensor noise; the paper's
    # three cases reverse at 1.3, 7.1 and 31 m/s^2
    assert not any("disagree" in w or "one acceleration" in w for w in res.warnings)
    assert res.reversal_acceleration["2mm_20Hz"] > 20 * res.reversal_acceleration["15mm_1p5Hz"]
    assert max(a.floor_nrmse for lv in res.agreement.values() for a in lv.values()) < 0.025


def test_twin_noise_free_force_within_2_percent(twin_fit):
    res, store = twin_fit
    with (
        h5py.File(SAMPLE / "twin" / "truth" / "truth.h5", "r") as truth,
        h5py.File(store, "r") as h5,
    ):
        for f in res.fits:
            for name in ("15mm_1p5Hz", "5mm_6Hz", "2mm_20Hz"):
                seg = next(
                    s
                    for s in h5[f"damper_tests/{name}/segments"].values()
                    if s.attrs["current_a"] == f.current_a
                )
                clean = truth[f"damper_tests/{name}/force"][
                    seg.attrs["row_start"] : seg.attrs["row_stop"]
                ]
                model = h5[f"identification/damper/{f.current_a:g}A/{name}_model_force"][...]
                assert np.sqrt(np.mean((model - clean) ** 2)) <= 0.02 * np.sqrt(np.mean(clean**2))


def test_dissipative_domain_of_identified_bounds(twin_fit):
    res, store = twin_fit
    lo, hi = res.bounds()
    dd = dissipative_domain(lo.model, hi.model)
    f_lb, f_ub, v = dd["force_lb"], dd["force_ub"], dd["velocity"]
    assert np.abs(f_ub).max() > 4 * np.abs(f_lb).max()
    assert np.mean(f_ub * v) < 0 and np.mean(f_lb * v) < 0  # both dissipate
    # the validation stage stores Fig. 21; identify no longer writes an unread copy
    with h5py.File(store, "r") as h5:
        assert "dissipative_domain" not in h5["identification/damper"]


def test_standard_errors_and_correlations(twin_fit):
    res, _ = twin_fit
    for f in res.fits:
        assert f.correlation.shape == (5, 5)
        np.testing.assert_allclose(np.diag(f.correlation), 1.0, atol=1e-9)
        for p in f.parameters.values():
            assert p.stderr >= 0 and np.isfinite(p.stderr)
    # one damper behind the three cases: leaving one out flags no parameter; at 1 A it
    # moves none further than a few residual standard errors (measured at most 2.6x),
    # the invariants by under 1 %
    assert all(p.case_stderr is not None for f in res.fits for p in f.parameters.values())
    assert not any("between the fits that leave one case out" in w for w in res.warnings)
    ub = res.fits[1].parameters
    assert all(p.case_stderr < 5 * p.stderr for p in ub.values())
    assert all(ub[k].case_stderr < 0.01 * abs(ub[k].value) for k in KEYS)


def test_real_campaign(tmp_path):
    store = tmp_path / "mts.h5"
    run_ingest(SAMPLE / "mts_utfsm", store)
    res = identify_damper(store)
    assert [f.current_a for f in res.fits] == [0.0, 0.25, 0.5, 0.75, 1.0]
    for f in res.fits:
        assert all(v < 0.2 for v in f.record_nrmse.values())  # fitted, per record
        assert set(res.holdout[f.current_a]) == {"2mm_5Hz", "5mm_3Hz", "10mm_2Hz"}
        assert all(v < 0.5 for v in res.holdout[f.current_a].values())  # predicted
    # hysteretic force grows with current; the current model interpolates it
    fh = [f.parameters["hysteretic_force"].value for f in res.fits]
    assert np.all(np.diff(fh) > 0)
    mid = model_at_current(res.current_model, 0.6)
    assert fh[2] < invariants(mid)["hysteretic_force_n"] < fh[3]
    rec = json.loads(json.dumps(res.to_json()))
    assert rec["fits"][4]["parameters"]["viscous"]["unit"] == "N s/m"
    # the cases move the viscous coefficient far more than its residual standard error
    # says (measured 4.6-9x at 0.25-1 A): the case standard error reports it
    for f in res.fits[1:]:
        c = f.parameters["viscous"]
        assert c.case_stderr > 3 * c.stderr, f.current_a
    assert rec["fits"][4]["parameters"]["viscous"]["case_stderr"] > 0
    # at 0 A the cases differ where every class gives the same force (the 2 mm one was
    # recorded another day); at 0.5-1 A they agree within a few percent
    floor = {lv: {k: a.floor_nrmse for k, a in d.items()} for lv, d in res.agreement.items()}
    assert floor[0.0]["2mm_5Hz"] > 0.08 and res.agreement[0.0]["2mm_5Hz"].relative_bias > 0.1
    assert all(v < 0.04 for lv in (0.5, 0.75, 1.0) for v in floor[lv].values())
    assert any(w.startswith("0 A: the records disagree") for w in res.warnings)
    # the three cases reverse at one acceleration (omega^2 x amplitude, 1.6 m/s^2)
    assert all(1.4 < a < 1.8 for a in res.reversal_acceleration.values())
    assert any(w.startswith("the damper cases reverse at about one") for w in res.warnings)
    assert rec["agreement"]["0.0"]["2mm_5Hz"]["floor_nrmse"] == floor[0.0]["2mm_5Hz"]
    with h5py.File(store) as h5:
        assert h5["identification/damper/0A"].attrs["2mm_5Hz_agreement_floor"] > 0.08
    # records of this damper no fit saw (another day, other rates): predicted, and told
    held = tmp_path / "heldout.h5"
    run_ingest(SAMPLE / "mts_utfsm_heldout", held)
    pred = predict_damper(store, held)
    got = {(r.name, r.level): r for r in pred.records}
    assert set(got) == {
        ("15Hz", 0.0),
        ("15Hz", 0.5),
        ("15Hz", 1.0),
        ("25mm0x25Hz", 0.0),
        ("25mm0x25Hz", 1.0),
        *(("5mm4Hz", lv) for lv in (0.0, 0.25, 0.5, 0.75, 1.0)),
    }
    for r in got.values():
        assert r.agreement_floor is not None and r.nrmse >= r.agreement_floor
    # 5 mm at 4 Hz, recorded right after the 5 mm / 3 Hz case: Eq. (11) predicts it within
    # 10 % at every current (measured 6.4-9.8 %; eq11tanh, `auto`'s choice, 5.2-8.7 %)
    assert all(got[("5mm4Hz", lv)].nrmse < 0.10 for lv in (0.0, 0.25, 0.5, 0.75, 1.0))
    # 9-12 Hz, 25 May 2022: 11-16 % more force at 0.5-1 A than the three cases at the
    # same velocity; the 0.29 Hz stroke at 0 A about 50 % more
    for level in (0.5, 1.0):
        (w,) = [w for w in pred.warnings if w.startswith(f"{level:g} A: the records disagree")]
        assert "15Hz 1" in w and "% more force" in w
    assert got[("25mm0x25Hz", 0.0)].agreement_floor > 0.2
    assert got[("25mm0x25Hz", 1.0)].agreement_floor < 0.03  # at 1 A the stroke agrees
    rate = [w for w in pred.warnings if "predicted at a rate it was not identified on" in w]
    assert sorted(w.split()[0] for w in rate) == ["15Hz", "25mm0x25Hz"]
    assert 3 < got[("15Hz", 1.0)].reversal_acceleration < 6
    assert got[("25mm0x25Hz", 0.0)].reversal_acceleration < 0.1
    # its report needs no validation (no screen): the prediction, overlaid per case
    from vscreen.reports.figures import _cases
    from vscreen.reports.html import write_report

    rep = write_report(held, tmp_path / "heldout.html")
    page = rep.html.read_text()
    assert "Prediction of records not used for fitting" in page and "holds no validation" in page
    assert "Table 1 equivalent" not in page and rep.figures == ("damper_prediction",)
    with h5py.File(held) as h5:
        cases = _cases(h5)
        assert [c for c, _ in cases] == ["15Hz", "25mm0x25Hz", "5mm4Hz"]  # one row per case
        keys = set(h5["prediction/damper"])
        assert all(f"{c}_{lv:g}A_predicted_force" in keys for c, segs in cases for lv in segs)


def test_empty_store_is_an_error(tmp_path):
    store = tmp_path / "c.h5"
    with h5py.File(store, "w") as h5:
        h5.attrs["kind"] = "campaign"
    with pytest.raises(StoreError, match="no damper tests"):
        identify_damper(store)
    with pytest.raises(StoreError, match="no such store"):
        identify_damper(tmp_path / "missing.h5")


def test_cli_identify_json_and_errors(twin_fit, tmp_path):
    _, store = twin_fit
    cmd = [sys.executable, "-m", "vscreen.cli.main", "identify"]
    proc = subprocess.run(
        [*cmd, "--target", "damper", "--store", str(store), "--json"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    rec = json.loads(proc.stdout)
    assert rec["target"] == "damper" and rec["seconds"] > 0
    p = rec["fits"][1]["parameters"]["hysteretic_force"]
    assert set(p) == FIT_PARAMETER_FIELDS
    assert set(rec["fits"][1]) >= {"correlation", "nrmse", "aic", "bic", "n_eff", "message"}
    bad = subprocess.run(
        [*cmd, "--target", "damper", "--store", str(tmp_path / "none.h5")],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert bad.returncode == 2 and "no such store" in bad.stderr
    assert "Traceback" not in bad.stderr


@pytest.mark.slow
def test_cli_identify_screen_json(tmp_path):
    store = tmp_path / "twin.h5"
    run_ingest(SAMPLE / "twin", store)
    params = tmp_path / "start.toml"  # starting values 30 % below Table 1
    params.write_text(
        "[screen]\nk_sx = 31476.2\nk_sz = 39965.8\nc_xs = 560\nc_zs = 560\n"
        "[motor]\nf_alpha_m = 1.568\n"
    )
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "vscreen.cli.main",
            "identify",
            "--target",
            "screen",
            "--store",
            str(store),
            "--params",
            str(params),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr
    rec = json.loads(proc.stdout)
    truth = ModelParams()
    assert rec["parameters"]["k_sx"]["value"] == pytest.approx(truth.screen.k_sx, rel=0.03)
    assert rec["parameters"]["f_alpha_m"]["value"] == pytest.approx(2.24, rel=0.05)
    assert set(rec["parameters"]["c_zs"]) == FIT_PARAMETER_FIELDS
    # the reported bounds are the ones the fit used: around the motor-only estimate
    # of f_alpha_m, not around the starting value (issue 9)
    for run in rec["runs"].values():
        fam = run["parameters"]["f_alpha_m"]
        assert fam["lower"] == pytest.approx(fam["initial"] / 3, rel=1e-9)
        assert fam["initial"] != pytest.approx(1.568, rel=1e-3)
    assert len(rec["runs"]) == 3 and rec["seconds"] < 300
    with h5py.File(store, "r") as h5:
        assert h5["identification/screen/runs/run1/x_a"].attrs["unit"] == "m"


@pytest.mark.slow
def test_free_exponent_comes_back(twin_fit):
    """--free-n: n (Table 1: 2) and the invariants of the 1 A model are recovered."""
    from vscreen.identification.bw_fit import fit_bouc_wen
    from vscreen.pipeline.identify import read_damper_records

    _, store = twin_fit
    fit = fit_bouc_wen(read_damper_records(store)[1.0], 1.0, free_n=True, offset=True)
    assert fit.parameters["n"].value == pytest.approx(2.0, rel=0.02)
    assert fit.parameters["n"].stderr > 0
    inv = invariants(ModelParams().damper.ub)
    for name, key in KEYS.items():
        assert fit.parameters[name].value == pytest.approx(inv[key], rel=0.05), name
    assert max(fit.record_nrmse.values()) < 0.02
