"""Records whose control level switches during them (Dyke's white-noise tests of the
Spencer et al. 1997 damper): the level-dependent model with the field's lag, its joint
fit at two levels, and the pipeline (ingest, identify, predict, report) on NEES-style
exports.

The truth of the recovery tests is Spencer et al.'s (1997) own identified damper
(their Table: alpha_a 140 N/cm, alpha_b 695 N/cm/V, c0 21.0 + 3.50 V N s/cm, c1 283 +
2.95 V N s/cm, k0 46.9 N/cm, k1 5.00 N/cm, gamma = beta = 363 cm^-2, A = 301, n = 2,
eta = 190 1/s), in vscreen's scale (z saturating at 1: alpha times sqrt(A / (gamma +
beta)) = 0.644 cm, A over that).
"""

from __future__ import annotations

import dataclasses as dc
import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

from vscreen.identification.bw_fit import DamperRecordData, model_force
from vscreen.identification.level_fit import fit_level_history, history_levels, split_levels
from vscreen.model.dampers import damper_response, dissipated_energy
from vscreen.model.levels import (
    LevelDependentModel,
    kernel_row,
    lagged_level,
    level_dependent_response,
    model_from_row,
)
from vscreen.model.params import (
    BoucWenParams,
    BoucWenPlayParams,
    BoucWenTanhParams,
    SpencerParams,
)
from vscreen.pipeline.ingest import run_ingest
from vscreen.pipeline.manifest import ManifestError
from vscreen.pipeline.rawio import RawFormatError


@pytest.fixture
def cli_runner():
    from typer.testing import CliRunner

    from vscreen.cli.main import app

    runner = CliRunner()
    return lambda args: runner.invoke(app, args)


Z_SAT = math.sqrt(301 / 726) * 1e-2
"""Spencer et al.'s z at saturation [m]: their alpha [N/m] times this is vscreen's [N]."""
A_Z = 301 / Z_SAT * 1e-2
"""Their A over z at saturation: vscreen's A [1/m] (1/A = 21.4 um, the yield displacement)."""
LAG = 1 / 190
"""Their eta = 190 1/s [s]."""
FS_NEES = 3004.8


def spencer_1997(volts: float) -> SpencerParams:
    """Spencer et al.'s (1997) damper at a constant voltage, in vscreen's scale."""
    return SpencerParams(
        current=volts,
        alpha=(14000 + 69500 * volts) * Z_SAT,
        c0=2100 + 350 * volts,
        k0=4690,
        c1=28300 + 295 * volts,
        k1=500,
        A=A_Z,
        gamma=A_Z / 2,
        beta=A_Z / 2,
        n=2.0,
    )


TRUTH = LevelDependentModel((0.0, 2.25), (spencer_1997(0.0), spencer_1997(2.25)), lag_s=LAG)
"""Spencer et al.'s damper between 0 and 2.25 V (linear in the lagged voltage, as theirs)."""


def _white_noise_test(
    seed: int, seconds: float, band_hz: float, peak_m: float, fs: float, high: float = 2.25
):
    """Displacement band-limited to ``band_hz``, at rest at both ends, and a voltage switched
    between 0 and ``high`` at random every 20-200 ms (Dyke's white-noise tests: 2.25 V)."""
    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    t = np.arange(n) / fs
    x = sosfiltfilt(butter(4, band_hz, fs=fs, output="sos"), rng.standard_normal(n))
    x *= np.clip(np.minimum(t, seconds - t) / 0.5, 0, 1)  # ramped from and to rest
    x *= peak_m / np.max(np.abs(x))
    volts, k, on = np.zeros(n), 0, 0
    while k < n:
        m = int(rng.uniform(0.02, 0.2) * fs)
        volts[k : k + m] = high * on
        on, k = 1 - on, k + m
    return t, x, volts


def _record(seed, seconds=4.0, band_hz=20.0, peak_m=0.008, fs=1500.0, model=TRUTH, name="r"):
    high = model.levels[-1]
    t, x, volts = _white_noise_test(seed, seconds, band_hz, peak_m, fs, high)
    v = np.gradient(x, 1 / fs)
    f = level_dependent_response(model, volts, x, v, 1 / fs)
    f = f + np.random.default_rng(seed + 100).normal(0, 0.01 * np.std(f), f.size)
    return DamperRecordData(name=name, x=x, v=v, force=f, dt=1 / fs, level=volts)


CLASSES = (
    BoucWenParams(alpha=2e4, beta=1.5e4, A=3.5e4, gamma=120.0, c=900.0),
    BoucWenTanhParams(bw=BoucWenParams(alpha=2e4, beta=1.5e4, A=3.5e4, gamma=90.0), f_v=60.0),
    BoucWenPlayParams(
        base=BoucWenTanhParams(bw=BoucWenParams(alpha=2e4, beta=1.5e4, A=3.5e4, gamma=90.0)),
        share=0.3,
        gap=3e-4,
    ),
    spencer_1997(1.0),
)


def _motion(fs=2000.0, seconds=2.0):
    t = np.arange(int(seconds * fs)) / fs
    x = 0.004 * np.sin(2 * np.pi * 3 * t) + 0.0015 * np.sin(2 * np.pi * 11.3 * t)
    return t, x, np.gradient(x, 1 / fs), 1 / fs


# --- the model: invariants and limits -------------------------------------------------


@pytest.mark.parametrize("model", CLASSES, ids=lambda m: type(m).__name__)
def test_one_level_or_equal_models_are_the_class_itself(model):
    t, x, v, dt = _motion()
    own = damper_response(model, x, v, dt)
    one = LevelDependentModel((0.5,), (model,))
    np.testing.assert_allclose(
        level_dependent_response(one, 0.5, x, v, dt), own, rtol=1e-13, atol=1e-9
    )
    # a switching command between two equal models changes nothing, whatever the lag
    two = LevelDependentModel((0.0, 1.0), (model, model), lag_s=0.004)
    switching = (np.sin(2 * np.pi * 7 * t) > 0).astype(float)
    np.testing.assert_allclose(level_dependent_response(two, switching, x, v, dt), own, atol=1e-9)
    # the step parameters of a row are the model's own
    assert model_from_row(model, kernel_row(model)[1], model.current) == model


def test_the_field_lags_the_command_by_a_first_order_lag():
    dt, lag = 1e-4, 5e-3
    step = np.r_[np.zeros(10), np.ones(500)]
    u = lagged_level(step, dt, lag)
    k = np.arange(500)
    # exact for a command held over each sample: 1 - exp(-(k + 1) dt / lag) after the step
    np.testing.assert_allclose(u[10:], 1 - np.exp(-(k + 1) * dt / lag), rtol=1e-12)
    assert np.all(u[:10] == 0)
    np.testing.assert_array_equal(lagged_level(step, dt, 0.0), step)
    # one time constant given twice is the one-way lag
    np.testing.assert_array_equal(lagged_level(step, dt, lag, lag), u)


def test_the_field_rises_and_decays_with_their_own_time_constants():
    dt, up, down = 1e-4, 3e-3, 12e-3
    cmd = np.r_[np.zeros(10), np.ones(400), np.zeros(400)]
    u = lagged_level(cmd, dt, up, down)
    k = np.arange(400)
    rise = 1 - np.exp(-(k + 1) * dt / up)
    np.testing.assert_allclose(u[10:410], rise, rtol=1e-12)
    np.testing.assert_allclose(u[410:], rise[-1] * np.exp(-(k + 1) * dt / down), rtol=1e-12)
    # reversed: a command stepping down from a held high level decays with lag_down_s
    w = lagged_level(1.0 - cmd, dt, up, down)
    np.testing.assert_allclose(w[10:410], np.exp(-(k + 1) * dt / down), rtol=1e-12)
    # rising as the fast one-way lag and decaying as the slow one, the field is never
    # below either of them, whatever the command, nor above the command's range
    t = np.arange(4000) * dt
    sw = (np.sin(2 * np.pi * 23 * t) > 0).astype(float)
    both = lagged_level(sw, dt, up, down)
    one_way = np.maximum(lagged_level(sw, dt, up), lagged_level(sw, dt, down))
    assert np.all(both >= one_way - 1e-12)
    assert np.all((both >= 0) & (both <= 1))
    assert np.max(both - one_way) > 0.05  # and it differs from both


@pytest.mark.parametrize("model", CLASSES, ids=lambda m: type(m).__name__)
def test_a_switching_level_dissipates_and_lies_between_its_levels(model):
    t, x, v, dt = _motion()
    strong = model_from_row(model, kernel_row(model)[1] * _force_rows(model, 3.0), 1.0)
    lev = LevelDependentModel((0.0, 1.0), (model, strong), lag_s=0.003)
    switching = (np.sin(2 * np.pi * 4 * t) > 0).astype(float)
    f = level_dependent_response(lev, switching, x, v, dt)
    assert dissipated_energy(f, v, dt) > 0
    # a model at a level in between: its force in between (monotone in the level)
    weak_f = damper_response(model, x, v, dt)
    strong_f = damper_response(strong, x, v, dt)
    mid_f = damper_response(lev.at(0.5), x, v, dt)
    half = x.size // 2  # past the start from rest
    lo, hi = np.minimum(weak_f, strong_f)[half:], np.maximum(weak_f, strong_f)[half:]
    scale = np.max(np.abs(strong_f))
    assert np.all(mid_f[half:] >= lo - 0.02 * scale)
    assert np.all(mid_f[half:] <= hi + 0.02 * scale)


def _force_rows(model, k: float) -> np.ndarray:
    """Factors of a kernel row that multiply its forces and dampings by ``k``."""
    kind, row = kernel_row(model)
    out = np.ones_like(row)
    out[[0, 1, 3] if kind == "spencer" else [4, 5, 6]] = k  # alpha, c0, c1 / gamma, c, f_v
    return out


def test_a_model_of_one_class_per_level():
    with pytest.raises(ValueError, match="one class"):
        LevelDependentModel((0.0, 1.0), (CLASSES[0], CLASSES[3]))
    with pytest.raises(ValueError, match="increase"):
        LevelDependentModel((1.0, 0.0), (CLASSES[0], CLASSES[0]))


# --- the joint fit: recovery -------------------------------------------------------------


def test_eq11_at_two_levels_and_its_lag_come_back():
    low = BoucWenParams(current=0.0, alpha=2e4, beta=1.5e4, A=3.5e4, gamma=100.0, c=800.0)
    high = BoucWenParams(current=2.0, alpha=2e4, beta=1.5e4, A=3.5e4, gamma=700.0, c=2500.0)
    truth = LevelDependentModel((0.0, 2.0), (low, high), lag_s=0.008)
    recs = [
        _record(1, 3.0, model=truth, name="a"),
        _record(2, 3.0, band_hz=40.0, peak_m=0.003, model=truth, name="b"),
    ]
    assert history_levels(recs) == (0.0, 2.0)
    fit = fit_level_history(recs, "eq11", unit="V")
    v = fit.values
    assert v["hysteretic_force"] == pytest.approx(100.0, rel=0.03)  # gamma: p saturates at 1
    assert v["hysteretic_force_high"] == pytest.approx(700.0, rel=0.02)
    assert v["viscous"] == pytest.approx(800.0, rel=0.05)
    assert v["viscous_high"] == pytest.approx(2500.0, rel=0.02)
    assert v["level_lag"] == pytest.approx(0.008, rel=0.03)
    assert v["level_lag_down"] == pytest.approx(0.008, rel=0.03)  # one lag both ways
    assert fit.nrmse < 0.012
    lo, hi = split_levels(fit)
    assert (lo.current_a, hi.current_a) == (0.0, 2.0)
    assert lo.values["hysteretic_force"] == v["hysteretic_force"]
    assert hi.values["hysteretic_force"] == v["hysteretic_force_high"]
    assert hi.values["yield_displacement"] == v["yield_displacement"]  # one shape
    assert set(lo.parameters) == set(hi.parameters)
    assert lo.correlation.shape == (len(lo.parameters),) * 2
    # each level's statistics are the joint fit's, with its variable count
    assert lo.nvarys == hi.nvarys == len(fit.parameters) > len(lo.parameters)
    assert (lo.redchi, lo.bic) == (fit.redchi, fit.bic)
    assert f"# variables        = {len(fit.parameters)} (the joint fit's" in lo.fit_report()
    # the fit's model predicts an unseen record of the same damper
    new = _record(9, 3.0, band_hz=10.0, model=truth, name="c")
    err = np.sqrt(np.mean((model_force(fit.model, new) - new.force) ** 2)) / np.std(new.force)
    assert err < 0.015


def test_a_field_that_rises_faster_than_it_decays_comes_back():
    low = BoucWenParams(current=0.0, alpha=2e4, beta=1.5e4, A=3.5e4, gamma=100.0, c=800.0)
    high = BoucWenParams(current=2.0, alpha=2e4, beta=1.5e4, A=3.5e4, gamma=700.0, c=2500.0)
    truth = LevelDependentModel((0.0, 2.0), (low, high), lag_s=0.005, lag_down_s=0.015)
    recs = [
        _record(1, 3.0, model=truth, name="a"),
        _record(2, 3.0, band_hz=40.0, peak_m=0.003, model=truth, name="b"),
    ]
    fit = fit_level_history(recs, "eq11", unit="V")
    v = fit.values
    assert v["level_lag"] == pytest.approx(0.005, rel=0.05)
    assert v["level_lag_down"] == pytest.approx(0.015, rel=0.05)
    assert v["hysteretic_force_high"] == pytest.approx(700.0, rel=0.02)
    assert fit.nrmse < 0.012
    # fitted with one lag both ways, the same records leave a larger error
    one_way = dc.replace(fit.model, lag_down_s=fit.model.lag_s)
    err = np.sqrt(np.mean((model_force(one_way, recs[0]) - recs[0].force) ** 2))
    assert err / np.std(recs[0].force) > 2 * fit.nrmse


@pytest.mark.slow
def test_spencers_1997_damper_comes_back_from_white_noise_tests():
    recs = [_record(1, name="a"), _record(2, band_hz=50.0, peak_m=0.004, name="b")]
    fit = fit_level_history(recs, "spencer", unit="V")
    v = fit.values
    lo, hi = TRUTH.models
    for name, attr in (("hysteretic_force", "alpha"), ("c0", "c0"), ("c1", "c1")):
        assert v[name] == pytest.approx(getattr(lo, attr), rel=0.03), name
        assert v[name + "_high"] == pytest.approx(getattr(hi, attr), rel=0.02), name
    assert v["yield_displacement"] == pytest.approx(1 / A_Z, rel=0.02)
    # crossed in a few samples after the slow reversals of a random record
    assert fit.parameters["yield_displacement"].determined
    assert v["level_lag"] == pytest.approx(LAG, rel=0.02)
    assert v["level_lag_down"] == pytest.approx(LAG, rel=0.02)
    assert fit.nrmse < 0.012  # the 1 % noise


# --- the pipeline: NEES-style exports ---------------------------------------------------


def _nees_file(path: Path, seed: int, seconds: float, band_hz: float, peak_cm: float) -> None:
    """A white-noise test as Dyke's NEES converted CSVs write it: time to 6 significant
    digits, cm and cm/s, the commanded voltage ``Y`` with a 12 mV offset and noise, a
    separator at each line's end, the force along the piston's velocity."""
    t, x, volts = _white_noise_test(seed, seconds, band_hz, peak_cm / 100, FS_NEES)
    rng = np.random.default_rng(seed + 50)
    y = volts + 0.012 + rng.normal(0, 5e-4, t.size)
    v = np.gradient(x, 1 / FS_NEES)
    f = level_dependent_response(TRUTH, y, x, v, 1 / FS_NEES) + rng.normal(0, 8, t.size)
    rows = [
        f"{a:.6g},{100 * b:.5g},{c:.5g},{'3004.8' if k == 0 else ''},{100 * e:.5g},{-g:.7g},\n"
        for k, (a, b, c, e, g) in enumerate(zip(t, x, y, v, f, strict=True))
    ]
    path.write_text('"t","D","Y","fs","V","F",\n' + "".join(rows))


NEES_ENTRY = (
    '[[damper_test]]\nname = "{name}"\nfile = "{name}.csv"\nforce_channel = "F"\n'
    'force_sign = -1\ndisplacement_channel = "D"\ndisplacement_scale = 0.01\n'
    'current_channel = "Y"\nsegmentation = "level_history"\ncontrol = "voltage_v"\n'
    'excitation = "random"\n{extra}'
)


def _nees_campaign(root: Path, specs, extra: str = "") -> Path:
    root.mkdir(parents=True)
    text = []
    for name, seed, seconds, band, peak in specs:
        _nees_file(root / f"{name}.csv", seed, seconds, band, peak)
        text.append(NEES_ENTRY.format(name=name, extra=extra))
    (root / "campaign.toml").write_text("\n".join(text))
    return root


def test_a_level_history_is_ingested_as_one_record_with_its_level(tmp_path):
    root = _nees_campaign(tmp_path / "nees", [("ranran", 1, 3.0, 20.0, 0.8)])
    res = run_ingest(root, tmp_path / "c.h5")
    (rec,) = res.damper_records
    (seg,) = rec.segments
    assert math.isnan(seg.level)
    assert seg.level_range == pytest.approx((0.012, 2.26), abs=0.002)
    assert seg.level_series.shape == seg.force.shape
    assert rec.summary(root).segments[0].level_range == seg.level_range
    with h5py.File(tmp_path / "c.h5") as h5:
        (g,) = h5["damper_tests/ranran/segments"].values()
        assert g.attrs["level_history"] and g["level"].attrs["unit"] == "V"
        np.testing.assert_array_equal(g["level"][...], seg.level_series)


def test_inspect_proposes_a_white_noise_level_history_and_its_entry_ingests(tmp_path):
    from vscreen.pipeline.inspection import inspect_file

    root = tmp_path / "nees"
    root.mkdir()
    _nees_file(root / "ranran.csv", 1, 3.0, 20.0, 0.8)
    got = inspect_file(root / "ranran.csv")
    entry = got.manifest
    assert 'segmentation = "level_history"' in entry and 'control = "voltage_v"' in entry
    # broadband: not proposed as a sine of its zero crossings' frequency
    assert 'excitation = "random"' in entry and "frequency_hz" not in entry
    assert "the file gives none (0.001 for mm, 0.01 for cm)" in entry
    (root / "campaign.toml").write_text(
        entry.replace("displacement_scale = 0.001", "displacement_scale = 0.01")
    )
    (rec,) = run_ingest(root, tmp_path / "c.h5").damper_records
    (seg,) = rec.segments
    assert seg.level_range == pytest.approx((0.012, 2.26), abs=0.002)


def test_level_history_manifest_mistakes_are_one_line_each(tmp_path):
    root = _nees_campaign(tmp_path / "nees", [("ranran", 1, 3.0, 20.0, 0.8)])
    m = root / "campaign.toml"
    entry = m.read_text()
    m.write_text(entry.replace('current_channel = "Y"\n', ""))
    with pytest.raises(ManifestError, match="current_channel: required with segmentation"):
        run_ingest(root, tmp_path / "a.h5")
    m.write_text(entry + "voltages_v = [0.0, 1.0, 2.0]\n")
    with pytest.raises(ManifestError, match=r"takes the low and the high level .* \[low, high\]"):
        run_ingest(root, tmp_path / "b.h5")
    m.write_text(entry + "voltages_v = [0.0, 1.5]\n")
    with pytest.raises(ManifestError, match=r"switches between 0.0\d+ and 2.26 V, the manifest"):
        run_ingest(root, tmp_path / "c.h5")
    m.write_text(entry.replace('current_channel = "Y"', 'current_channel = "fs"'))
    with pytest.raises(RawFormatError, match="level channel .fs.: line 3 has no level"):
        run_ingest(root, tmp_path / "d.h5")


def test_a_level_channel_that_does_not_switch_is_not_a_level_history(tmp_path):
    root = tmp_path / "const"
    root.mkdir()
    t = np.arange(3000) / 1000
    x = 0.005 * np.sin(2 * np.pi * 2 * t)
    rows = "".join(
        f"{a:.4f},{1e3 * b:.4f},{500 * c:.2f},1.0\n" for a, b, c in zip(t, x, x, strict=True)
    )
    (root / "rec.csv").write_text("time (s),displacement (mm),force (N),Level (V)\n" + rows)
    (root / "campaign.toml").write_text(
        '[[damper_test]]\nname = "rec"\nfile = "rec.csv"\nforce_channel = "force"\n'
        'displacement_channel = "displacement"\ncurrent_channel = "Level"\n'
        'segmentation = "level_history"\ncontrol = "voltage_v"\nexcitation = "random"\n'
    )
    with pytest.raises(ManifestError, match=r"stays at 1 V .* a record at one level"):
        run_ingest(root, tmp_path / "c.h5")


@pytest.mark.slow
def test_white_noise_tests_end_to_end_identify_predict_report(tmp_path, cli_runner):
    """Three records of the Spencer 1997 damper as Dyke's NEES exports, then a fourth
    never fitted: auto chooses Spencer, finds the lag, predicts the fourth."""
    train = _nees_campaign(
        tmp_path / "train",
        [
            ("ranran_20", 1, 5.0, 20.0, 1.0),
            ("ranran_50", 2, 5.0, 50.0, 0.4),
            ("ransim", 3, 5.0, 20.0, 0.6),
        ],
    )
    test = _nees_campaign(tmp_path / "test", [("slow", 7, 5.0, 8.0, 1.5)])
    store, other = tmp_path / "train.h5", tmp_path / "test.h5"
    for src, dst in ((train, store), (test, other)):
        assert cli_runner(["ingest", str(src), "--store", str(dst)]).exit_code == 0
    res = cli_runner(
        ["identify", "--target", "damper", "--store", str(store), "--model", "auto", "--json"]
    )
    assert res.exit_code == 0, res.output
    got = json.loads(res.stdout)
    assert got["model_class"] == "spencer"
    assert got["level_lag_s"] == pytest.approx(LAG, rel=0.03)
    assert got["level_lag_down_s"] == pytest.approx(LAG, rel=0.03)
    assert got["score"] == "leave-one-out NRMSE"
    assert [f["current_a"] for f in got["fits"]] == pytest.approx([0.012, 2.26], abs=0.002)
    assert max(got["holdout"][next(iter(got["holdout"]))].values()) < 0.03
    assert got["scores"]["spencer"] < 0.5 * min(
        v for k, v in got["scores"].items() if k != "spencer"
    )
    res = cli_runner(
        ["predict", "--target", "damper", "--model", str(store), "--store", str(other), "--json"]
    )
    assert res.exit_code == 0, res.output
    pred = json.loads(res.stdout)
    (rec,) = pred["records"]
    assert rec["nrmse"] < 0.03 and rec["level_range"] == pytest.approx([0.012, 2.26], abs=0.005)
    assert not pred["warnings"]
    assert pred["model"]["level_lag"] == "identified"
    assert pred["model"]["level_lag_down_s"] == got["level_lag_down_s"]
    res = cli_runner(["report", "--store", str(other), "-o", str(tmp_path / "p.html")])
    assert res.exit_code == 0, res.output
    page = (tmp_path / "p.html").read_text()
    assert "records whose level switches, not used for fitting, predicted" in page
    assert "switching" in page
    # the training store's report: both lags, and no Table 1 value beside a voltage's fit
    from vscreen.pipeline.h5store import open_campaign, read_record
    from vscreen.pipeline.identify import DamperIdentification, lags_in_words
    from vscreen.reports.html import _table1

    with open_campaign(store) as h5:
        ident = read_record(h5, "identification/damper", DamperIdentification)
    rows = [r for r in _table1(None, ident, None) if r["name"].startswith("damper ")]
    assert rows and all(r["paper"] == "—" for r in rows)
    res = cli_runner(["report", "--store", str(store), "-o", str(tmp_path / "t.html")])
    assert res.exit_code == 0, res.output
    lags = lags_in_words(got["level_lag_s"], got["level_lag_down_s"])
    assert f"the field lagging the command by {lags}." in (tmp_path / "t.html").read_text()


def _csv_record(path: Path, t, x, f, level=None) -> None:
    cols = [t, 1e3 * x, f] + ([level] if level is not None else [])
    head = "time (s),displacement (mm),force (N)" + (",Level (V)" if level is not None else "")
    rows = "".join(",".join(f"{c:.6g}" for c in row) + "\n" for row in zip(*cols, strict=True))
    path.write_text(head + "\n" + rows)


def _eq11_campaigns(tmp_path: Path) -> tuple[Path, Path]:
    """An Eq. (11) damper between 0 and 2 V (8 ms lag): two switching white-noise records
    (plain CSV with the level), and sines at 0, 1 and 2 V, one file each."""
    low = BoucWenParams(current=0.0, alpha=2e4, beta=1.5e4, A=3.5e4, gamma=100.0, c=800.0)
    high = BoucWenParams(current=2.0, alpha=2e4, beta=1.5e4, A=3.5e4, gamma=700.0, c=2500.0)
    truth = LevelDependentModel((0.0, 2.0), (low, high), lag_s=0.008)
    fs = 1000.0
    hist = tmp_path / "hist"
    hist.mkdir()
    entry = (
        '[[damper_test]]\nname = "{n}"\nfile = "{n}.csv"\nforce_channel = "force"\n'
        'displacement_channel = "displacement"\ncontrol = "voltage_v"\n'
    )
    text = []
    for k, (band, peak) in enumerate(((15.0, 0.006), (35.0, 0.002))):
        t, x, volts = _white_noise_test(k + 1, 4.0, band, peak, fs, high=2.0)
        f = level_dependent_response(truth, volts, x, np.gradient(x, 1 / fs), 1 / fs)
        _csv_record(hist / f"w{k}.csv", t, x, f, volts)
        text.append(
            entry.format(n=f"w{k}")
            + 'current_channel = "Level"\nsegmentation = "level_history"\nexcitation = "random"\n'
        )
    (hist / "campaign.toml").write_text("\n".join(text))
    const = tmp_path / "const"
    const.mkdir()
    text = []
    t = np.arange(int(4 * fs)) / fs
    for volts in (0.0, 1.0, 2.0):
        x = 0.005 * np.sin(2 * np.pi * 2 * t)
        f = level_dependent_response(truth, volts, x, np.gradient(x, 1 / fs), 1 / fs)
        _csv_record(const / f"s{volts:g}.csv", t, x, f)
        text.append(
            entry.format(n=f"s{volts:g}")
            + f'segmentation = "file"\nvoltages_v = [{volts}]\ncase = "sine"\n'
            + "amplitude_mm = 5\nfrequency_hz = 2\n"
        )
    (const / "campaign.toml").write_text("\n".join(text))
    return hist, const


def test_predict_crosses_constant_levels_and_level_histories(tmp_path):
    """A model fitted to level histories predicts sines at constant levels between its
    two (interpolated there), and a model fitted at constant levels predicts a level
    history (no lag known: said so)."""
    from vscreen.pipeline.identify import identify_damper
    from vscreen.pipeline.predict import predict_damper

    hist, const = _eq11_campaigns(tmp_path)
    hs, cs = tmp_path / "h.h5", tmp_path / "c.h5"
    run_ingest(hist, hs)
    run_ingest(const, cs)
    ih = identify_damper(hs, workers=1)
    assert ih.level_lag_s == pytest.approx(0.008, rel=0.05)
    assert [f.current_a for f in ih.fits] == [0.0, 2.0]
    # the sines at 0, 1 and 2 V, never fitted: 1 V between the model's two levels
    pred = predict_damper(hs, cs)
    got = {r.level: r.nrmse for r in pred.records}
    assert got[1.0] < 0.02 and pred.worst_nrmse < 0.04
    assert not any("outside the model's identified range" in w for w in pred.warnings)
    # the other way round: fitted at three constant levels, the switching records predicted
    identify_damper(cs, workers=1)
    pred = predict_damper(cs, hs)
    assert [r.level_range for r in pred.records] == [pytest.approx((0.0, 2.0))] * 2
    assert any("lag behind the commanded level is not identified" in w for w in pred.warnings)
    assert pred.worst_nrmse > 0.15 and pred.model["level_lag"] == "none"
    # with the coil's lag given (a datasheet's, a step test's), as if fitted to them
    pred = predict_damper(cs, hs, level_lag_s=0.008)
    assert pred.worst_nrmse < 0.03 and pred.model["level_lag_s"] == 0.008
    assert pred.model["level_lag_down_s"] == 0.008  # a given lag: one both ways
    assert not any("lag" in w for w in pred.warnings)


def test_inspect_proposes_a_level_history_for_a_switching_level(tmp_path):
    from vscreen.pipeline.inspection import inspect_file

    root = tmp_path / "nees"
    root.mkdir()
    _nees_file(root / "ranran.csv", 1, 3.0, 20.0, 0.8)
    entry = inspect_file(root / "ranran.csv").manifest
    assert 'segmentation = "level_history"' in entry and 'current_channel = "Y"' in entry
    volts = _white_noise_test(1, 3.0, 20.0, 0.008, FS_NEES)[2]
    switches = np.count_nonzero(np.diff(volts))  # the command, before offset and noise
    assert f"# the level switches {switches} times (" in entry
    assert 'control = "voltage_v"' in entry and 'excitation = "random"' in entry
    # as proposed, with the stroke in cm (the file does not say so) and no nominal sine
    keep = [ln for ln in entry.splitlines() if not ln.startswith(("amplitude_mm", "frequency_hz"))]
    (root / "campaign.toml").write_text(
        "\n".join(keep).replace("displacement_scale = 0.001", "displacement_scale = 0.01")
    )
    (rec,) = run_ingest(root, tmp_path / "c.h5").damper_records
    assert rec.segments[0].level_range == pytest.approx((0.012, 2.26), abs=0.005)


def test_holdout_and_a_mixed_store_of_level_histories(tmp_path):
    """--holdout of a switching record predicts it from the other; a store holding both
    kinds fits its constant levels and names the switching records it leaves out."""
    import shutil

    from vscreen.pipeline.identify import identify_damper

    hist, const = _eq11_campaigns(tmp_path)
    run_ingest(hist, tmp_path / "h.h5")
    got = identify_damper(tmp_path / "h.h5", model="eq11", holdout=("w1",), workers=1)
    (held,) = {tuple(v) for v in got.heldout.values()}
    assert held == ("w1",)
    assert got.heldout[0.0]["w1"] < 0.03 and not got.holdout  # one case: no leave-one-out
    mixed = tmp_path / "mixed"
    shutil.copytree(const, mixed)
    for f in hist.glob("*.csv"):
        shutil.copy(f, mixed)
    both = (const / "campaign.toml").read_text() + "\n" + (hist / "campaign.toml").read_text()
    (mixed / "campaign.toml").write_text(both)
    run_ingest(mixed, tmp_path / "m.h5")
    got = identify_damper(tmp_path / "m.h5", model="eq11", workers=1)
    assert [f.current_a for f in got.fits] == [0.0, 1.0, 2.0] and got.level_lag_s is None
    assert any(
        "2 damper records whose level switches (w0, w1) are not fitted" in w for w in got.warnings
    )
