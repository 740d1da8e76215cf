"""The damper model family: invariants, limits, recovery, the choice, and ``vscreen predict``."""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from vscreen.identification.agreement import (
    force_fade,
    record_agreement,
    reversal_accelerations,
    saturated_mask,
    yield_samples,
)
from vscreen.identification.bw_fit import DamperRecordData, fit_damper
from vscreen.model.boucwen import bw_response, from_invariants
from vscreen.model.dampers import (
    BoucWenPlayParams,
    BoucWenTanhParams,
    SpencerParams,
    damper_response,
    dissipated_energy,
    periodic_response,
    spencer_limit_eq11,
    spencer_response,
)
from vscreen.pipeline.identify import disagreement_warning, identify_damper, leave_one_out
from vscreen.pipeline.ingest import run_ingest
from vscreen.pipeline.predict import predict_damper
from vscreen.reports.html import write_report

FS = 1000.0
CASES = ((0.002, 5.0), (0.005, 3.0), (0.010, 2.0))
"""(amplitude [m], frequency [Hz]) of the three excitation cases, as the UTFSM campaign."""


def _sine(amp: float, freq: float, cycles: int = 6):
    t = np.arange(int(cycles * FS / freq)) / FS
    w = 2 * np.pi * freq
    return amp * np.sin(w * t), amp * w * np.cos(w * t)


def _models():
    bw = from_invariants(0.5, f_h=400.0, x_y=2e-4, r=0.4, c=1500.0)
    return [
        bw,
        BoucWenTanhParams(bw=bw, f_v=150.0, v_v=0.02),
        SpencerParams(
            current=0.5,
            alpha=400.0,
            c0=1500.0,
            k0=2000.0,
            c1=4e4,
            k1=300.0,
            A=5e3,
            gamma=3e3,
            beta=2e3,
        ),
        BoucWenPlayParams(base=BoucWenTanhParams(bw=bw, f_v=150.0, v_v=0.02), share=0.3, gap=3e-4),
    ]


CLASS_IDS = ["eq11", "eq11tanh", "spencer", "eq11play"]


@pytest.mark.parametrize("model", _models(), ids=CLASS_IDS)
@pytest.mark.parametrize(("amp", "freq"), CASES)
def test_every_class_dissipates_over_a_cycle(model, amp, freq):
    x, v = _sine(amp, freq)
    period = int(FS / freq)
    f = periodic_response(model, x, v, 1 / FS, period)
    # the energy taken from the riddle over whole steady cycles is positive
    assert dissipated_energy(f[-period:], v[-period:], 1 / FS) > 0


def test_spencer_with_a_thin_z_loop_dissipates_and_stays_bounded():
    # shape beta/gamma = 24 (sigma = gamma / A = 0.04 < 1/2), as fitted to the UTFSM records
    thin = dataclasses.replace(_models()[2], gamma=200.0, beta=4800.0)
    for amp, freq in CASES:
        x, v = _sine(amp, freq)
        period = int(FS / freq)
        f = periodic_response(thin, x, v, 1 / FS, period)
        assert dissipated_energy(f[-period:], v[-period:], 1 / FS) > 0
        zs = [spencer_response(thin, x[:k], v[:k], 1 / FS)[1][0] for k in range(50, x.size, 37)]
        assert max(abs(z) for z in zs) <= 1.0


@pytest.mark.parametrize("model", _models(), ids=CLASS_IDS)
def test_periodic_response_starts_on_the_loop_of_a_drifting_record(model):
    # 3 Hz at 1 kHz (no whole number of samples per period), a piston drifting
    # 0.3 mm per cycle, the record cut just after a reversal: what the model
    # gives from a long run-in is what periodic_response gives from the record
    # alone (a pre-run that jumps by the drift flips the hysteretic state)
    freq, amp = 3.0, 0.005
    t = np.arange(int(8 * FS / freq)) / FS
    w = 2 * np.pi * freq
    x = amp * np.sin(w * t) + 0.3e-3 * freq * t
    v = amp * w * np.cos(w * t) + 0.3e-3 * freq
    run_in = damper_response(model, x, v, 1 / FS)
    i0 = int((4 + 0.77) * FS / freq)  # just past the stroke's lower end
    f = periodic_response(model, x[i0:], v[i0:], 1 / FS, int(FS / freq))
    err = np.abs(f - run_in[i0:])
    assert np.max(err) < 0.03 * np.max(np.abs(run_in))


def test_eq11tanh_with_no_tanh_force_is_eq11_exactly():
    bw = _models()[0]
    x, v = _sine(0.005, 3.0)
    a = damper_response(BoucWenTanhParams(bw=bw, f_v=0.0, v_v=0.05), x, v, 1 / FS)
    np.testing.assert_array_equal(a, bw_response(bw, x, v, 1 / FS)[0])


def test_eq11play_without_a_gap_or_a_share_is_eq11tanh():
    tanh = _models()[1]
    x, v = _sine(0.005, 3.0)
    ref = damper_response(tanh, x, v, 1 / FS)
    for share, gap in ((0.3, 0.0), (0.0, 3e-4)):
        f = damper_response(BoucWenPlayParams(base=tanh, share=share, gap=gap), x, v, 1 / FS)
        np.testing.assert_allclose(f, ref, rtol=1e-12, atol=1e-9)


def test_eq11play_holds_its_share_for_the_gap_after_each_reversal():
    play = _models()[3]
    bw, s = play.base.bw, play.share
    x, v = _sine(0.002, 5.0, cycles=3)
    p = bw_response(bw, x, v, 1 / FS)[1]
    # F_play - F_tanh = -gamma s (q - p): the delayed state q, recovered from the forces
    q = p - (damper_response(play, x, v, 1 / FS) - damper_response(play.base, x, v, 1 / FS)) / (
        bw.gamma * s
    )
    turns = np.flatnonzero(np.diff(np.sign(v)) != 0)[1:]
    assert len(turns) >= 4
    for k in turns:
        travel = np.abs(x[k + 1 : k + 1 + int(FS / 10)] - x[k])  # half a cycle on
        inside = k + 1 + np.flatnonzero(travel < 0.95 * play.gap)
        past = k + 1 + np.flatnonzero(travel > 1.2 * play.gap)
        assert inside.size >= 3 and past.size
        assert np.ptp(q[inside]) < 1e-12  # the share keeps its state through the play
        assert np.sign(q[past[-1]]) == -np.sign(q[k])  # then yields the other way


def test_spencer_limits_are_eq11_and_a_dashpot():
    x, v = _sine(0.005, 3.0)
    sp = SpencerParams(
        current=0.0, alpha=300.0, c0=800.0, k0=0.0, c1=1e9, k1=0.0, A=8e3, gamma=5e3, beta=3e3
    )
    f_sp = damper_response(sp, x, v, 1 / FS)
    f_bw = damper_response(spencer_limit_eq11(sp), x, v, 1 / FS)
    assert np.max(np.abs(f_sp - f_bw)) < 1e-3 * np.max(np.abs(f_bw))
    dash = SpencerParams(current=0.0, alpha=0.0, c0=800.0, k0=0.0, c1=2400.0, k1=0.0)
    f = damper_response(dash, x, v, 1 / FS)
    np.testing.assert_allclose(f[10:], -(800 * 2400 / 3200) * v[10:], rtol=1e-3, atol=1e-6)


def test_spencer_stiff_state_is_stable_at_the_sampling_step():
    # 1 A on the UTFSM damper: yield over 20 um, 0.13 m/s; explicit steps of 1 ms would blow up
    sp = SpencerParams(
        current=1.0, alpha=1200.0, c0=4000.0, k0=80.0, c1=7e4, k1=0.0, A=5e4, gamma=3e4, beta=2e4
    )
    x, v = _sine(0.010, 2.0)
    f = damper_response(sp, x, v, 1 / FS)
    fine = damper_response(
        sp,
        np.interp(np.arange(4 * x.size) / 4, np.arange(x.size), x),
        np.interp(np.arange(4 * x.size) / 4, np.arange(x.size), v),
        0.25 / FS,
    )
    assert np.all(np.isfinite(f)) and np.max(np.abs(f)) < 2e4
    assert np.max(np.abs(f - fine[::4])) < 0.01 * np.max(np.abs(f))


def _records(model, level=0.5, noise=5.0, seed=1):
    rng = np.random.default_rng(seed)
    out = []
    for amp, freq in CASES:
        x, v = _sine(amp, freq)
        period = int(FS / freq)
        f = periodic_response(model, x, v, 1 / FS, period)
        out.append(
            DamperRecordData(
                name=f"{amp * 1e3:g}mm_{freq:g}Hz",
                x=x,
                v=v,
                force=f + noise * rng.standard_normal(f.size),
                dt=1 / FS,
                period=period,
            )
        )
    return out


def test_a_structural_damper_fifty_times_larger_is_recovered():
    """A 250 kN damper tested slowly (5-20 mm at 0.25-1 Hz), c = 3e6 N s/m: 150 times
    the viscous bound made for a lab damper, which the search bounds grow to fit."""
    from vscreen.identification.bw_fit import data_scales, model_at_level

    truth = from_invariants(1.0, f_h=1.5e5, x_y=1e-3, r=0.4, c=3e6)
    rng = np.random.default_rng(7)
    recs = []
    for amp, freq in ((0.005, 1.0), (0.010, 0.5), (0.020, 0.25)):
        fs = 500.0
        t = np.arange(int(3 * fs / freq)) / fs
        w = 2 * np.pi * freq
        x, v = amp * np.sin(w * t), amp * w * np.cos(w * t)
        f = periodic_response(truth, x, v, 1 / fs, int(fs / freq)) + 300.0
        f += 500.0 * rng.standard_normal(f.size)
        recs.append(DamperRecordData(f"{amp * 1e3:g}mm", x, v, f, 1 / fs, int(fs / freq)))
    scales = data_scales(recs)
    assert scales["damping"] > 100 and scales["force"] > 20
    assert set(data_scales(_records(_models()[0])).values()) == {1.0}  # lab size: as before
    fit = fit_damper(recs, 1.0, "eq11", offset=True)
    v = fit.values
    assert v["hysteretic_force"] == pytest.approx(1.5e5, rel=0.02)
    assert v["viscous"] == pytest.approx(3e6, rel=0.02)
    assert v["yield_displacement"] == pytest.approx(1e-3, rel=0.05)
    assert v["force_offset"] == pytest.approx(300.0, abs=100.0)
    assert max(fit.record_nrmse.values()) < 0.01
    assert not any(p.at_bound for p in fit.parameters.values())
    # the level-dependent form keeps the large values (no clamp at the lab bounds)
    coeffs = {k: [val] for k, val in v.items() if k != "force_offset"}
    coeffs["yield_displacement"] = [np.log(v["yield_displacement"])]  # log in level
    big = model_at_level("eq11", coeffs, 1.0)
    assert big.c == pytest.approx(v["viscous"], rel=1e-12)


def test_eq11tanh_recovery():
    truth = _models()[1]
    fit = fit_damper(_records(truth), 0.5, "eq11tanh", offset=True)
    v = fit.values
    assert v["tanh_force"] == pytest.approx(150.0, rel=0.1)
    assert v["tanh_velocity"] == pytest.approx(0.02, rel=0.15)
    assert v["viscous"] == pytest.approx(1500.0, rel=0.05)
    assert v["hysteretic_force"] == pytest.approx(400.0, rel=0.1)
    assert max(fit.record_nrmse.values()) < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["eq11", "eq11tanh"])
def test_warm_leave_one_out_scores_as_refits_from_scratch(kind):
    """Each leave-one-out refit started from the fit to all records (not from the
    global search) scores the held-out record the same, on a truth unlike Eq. 11."""
    recs = _records(_models()[1], noise=20.0, seed=4)
    base = fit_damper(recs, 0.5, "eq11", offset=True)
    full = base if kind == "eq11" else fit_damper(recs, 0.5, kind, start=base, offset=True)
    cold = leave_one_out(recs, 0.5, kind, offset=True)
    warm = leave_one_out(recs, 0.5, kind, warm=full, base=base, offset=True)
    assert warm.keys() == cold.keys() == {r.name for r in recs}
    for name in cold:
        assert warm[name] == pytest.approx(cold[name], abs=1e-3), name
    # and a held-out record is predicted worse than when it is fitted
    assert all(cold[r] >= full.record_nrmse[r] - 1e-4 for r in cold)


def test_eq11play_recovery():
    truth = _models()[3]
    fit = fit_damper(_records(truth), 0.5, "eq11play", offset=True)
    v = fit.values
    assert fit.model_class == "eq11play"
    assert v["play_share"] == pytest.approx(0.3, abs=0.03)
    assert v["play_gap"] == pytest.approx(3e-4, rel=0.1)
    assert v["hysteretic_force"] == pytest.approx(400.0, rel=0.1)
    assert max(fit.record_nrmse.values()) < 0.02


def test_spencer_fits_its_own_records():
    truth = _models()[2]
    fit = fit_damper(_records(truth), 0.5, "spencer", offset=True)
    assert fit.model_class == "spencer"
    # the force is recovered; its parameters trade off (c1 vs k0), reported as correlations
    assert max(fit.record_nrmse.values()) < 0.03


@pytest.mark.parametrize("model", _models(), ids=CLASS_IDS)
def test_records_of_one_damper_agree_past_the_reversals(model):
    if isinstance(model, SpencerParams):  # k0, k1 make its force depend on more than v
        model = dataclasses.replace(model, k0=0.0, k1=0.0)
    agree = record_agreement(_records(model, noise=5.0), travel=6e-4)
    assert set(agree) == {"2mm_5Hz", "5mm_3Hz", "10mm_2Hz"}
    for a in agree.values():
        assert a.floor_nrmse < 0.02 and abs(a.relative_bias) < 0.01
        assert 0 < a.compared < a.n_samples


def test_a_record_with_more_force_is_named_with_its_share():
    recs = _records(_models()[1], noise=5.0)
    warm = recs[2]  # 10 mm: 15 % more force, as a colder fluid or another session gives
    recs[2] = DamperRecordData(warm.name, warm.x, warm.v, 1.15 * warm.force, warm.dt, warm.period)
    agree = record_agreement(recs, travel=6e-4)
    assert agree["10mm_2Hz"].relative_bias == pytest.approx(0.15, abs=0.02)
    assert agree["10mm_2Hz"].floor_nrmse > 0.05  # from the 22 % of it the others cover
    # 2 mm against the mean of one scaled record and one not; 5 mm, beyond 2 mm's speeds,
    # against the scaled one alone
    assert agree["2mm_5Hz"].relative_bias == pytest.approx(1 / 1.075 - 1, abs=0.01)
    assert 1 / 1.15 - 1 - 0.01 < agree["5mm_3Hz"].relative_bias < 1 / 1.075 - 1
    w = disagreement_warning(0.5, "A", agree)
    assert w.startswith("0.5 A: the records disagree") and "10mm_2Hz 15% more force" in w
    assert w.endswith("(the fluid's temperature, the session or the level may differ)")
    # where the tests recorded a temperature, the warning gives them, coldest first
    w = disagreement_warning(0.5, "A", agree, {"2mm_5Hz": 31.0, "10mm_2Hz": 18.2, "5mm_3Hz": 30.4})
    assert "(temperatures 10mm_2Hz 18.2 °C, 5mm_3Hz 30.4 °C, 2mm_5Hz 31.0 °C;" in w
    assert disagreement_warning(0.5, "A", record_agreement(_records(_models()[1]), 6e-4)) is None


@pytest.mark.parametrize(("amp", "freq"), CASES)
def test_reversal_acceleration_of_a_sine_is_omega_squared_amplitude(amp, freq):
    x, v = _sine(amp, freq)
    acc = reversal_accelerations(v, 1 / FS)
    assert acc.size == 2 * 6 - 1 or acc.size == 2 * 6  # six cycles
    np.testing.assert_allclose(acc, (2 * np.pi * freq) ** 2 * amp, rtol=0.01)


def test_saturated_mask_counts_travel_from_the_last_reversal():
    # a triangle of 2 mm stroke: 1 mm up, 2 mm down, 2 mm up
    x = np.concatenate([np.linspace(0, 1e-3, 101), np.linspace(1e-3, -1e-3, 201)[1:]])
    x = np.concatenate([x, np.linspace(-1e-3, 1e-3, 201)[1:]])
    v = np.gradient(x)
    m = saturated_mask(x, v, travel=5e-4)
    assert not m[:101].any()  # before the first reversal the state is unknown
    down = m[101:301]
    assert not down[:45].any() and down[55:195].all()
    assert m[-100:].all()


@pytest.mark.parametrize(("amp", "freq"), [*CASES, (0.015, 1.5), (0.002, 20.0)])
def test_yield_samples_follow_the_travel_after_each_reversal(amp, freq):
    x, v = _sine(amp, freq)
    rng = np.random.default_rng(3)
    for width in (2e-5, 2e-4, 1e-3):
        # a sine travels `width` from a reversal in sqrt(2 width / (w^2 X)) seconds;
        # the count is of whole samples after the first one past the reversal
        expected = np.sqrt(2 * width / ((2 * np.pi * freq) ** 2 * amp)) * FS
        assert expected - 2 <= yield_samples(x, v, width) <= expected + 1
    assert yield_samples(x, v, 1e-7) == 0.0
    # velocity noise while at rest flips its sign without moving the piston: not counted
    rest = np.full(200, x[-1])
    xr = np.concatenate([x, rest])
    vr = np.concatenate([v, 1e-6 * rng.standard_normal(200)])
    assert yield_samples(xr, vr, 2e-4) == yield_samples(x, v, 2e-4)
    assert yield_samples(x, np.abs(v), 2e-4) == 0.0  # no reversal at all


def test_force_fade_is_the_change_of_a_sines_force_over_its_periods():
    x, v = _sine(0.005, 3.0, cycles=8)
    model = _eq11_at(0.5)
    f = periodic_response(model, x, v, 1 / FS, int(FS / 3.0))
    period = int(FS / 3.0)
    assert abs(force_fade(v, f, period)) < 1e-3  # one damper in a steady state
    ramp = 1 - 0.06 * np.arange(f.size) / f.size  # fading 6 % over the record
    # a line over the periods' levels: 6 % less one period's share at the ends
    assert force_fade(v, ramp * f, period) == pytest.approx(-0.06 * 7 / 8, rel=0.05)
    noisy = f + 20.0 * np.random.default_rng(1).standard_normal(f.size)
    assert abs(force_fade(v, noisy, period)) < 5e-3
    assert force_fade(v, f, 0) is None  # not a steady sine
    assert force_fade(v[: 3 * period], f[: 3 * period], period) is None  # too few periods


def _eq11_at(level):
    return from_invariants(level, f_h=150 + 900 * level, x_y=2e-4, r=0.3, c=900 + 600 * level)


def _vscreen(*args: str) -> subprocess.CompletedProcess:
    """The CLI in a subprocess, as a user runs it."""
    return subprocess.run(
        [sys.executable, "-m", "vscreen.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def _one_campaign(
    tmp_path, name, levels, model_at, cases=CASES, oil_c=None, gain=None, fade=None, cycles=6
):
    """A current-driven rig writing plain CSV (time, mm, N): one file per case, its levels
    one after the other, segmented by a schedule; with ``oil_c`` (case -> °C) an oil
    temperature column too, ``gain`` (case -> factor) scaling a case's force, ``fade``
    (case -> change) changing it linearly over each level's ``cycles`` periods."""
    root = tmp_path / name
    root.mkdir()
    text = [f'[campaign]\nname = "{name}"\n']
    for amp, freq in cases:
        stem = f"{amp * 1e3:g}mm_{freq:g}Hz"
        oil = f",{oil_c[stem]:.1f}" if oil_c else ""
        rows, sched, t0 = [], [], 0.0
        for level in levels:
            x, v = _sine(amp, freq, cycles=cycles)
            f = periodic_response(model_at(level), x, v, 1 / FS, int(FS / freq))
            f *= (gain or {}).get(stem, 1.0) * np.linspace(1, 1 + (fade or {}).get(stem, 0), f.size)
            f += 3.0 * np.random.default_rng(int(100 * level)).standard_normal(f.size)
            t = t0 + np.arange(x.size) / FS
            rows += [
                f"{a:.4f},{1e3 * b:.5f},{c:.2f}{oil}\n" for a, b, c in zip(t, x, f, strict=True)
            ]
            sched.append(f"[{t0:.4f}, {t[-1]:.4f}]")
            t0 = t[-1] + 1 / FS
        head = "time (s),displacement (mm),force (N)" + (",oil (°C)" if oil_c else "")
        (root / f"{stem}.csv").write_text(head + "\n" + "".join(rows))
        text.append(
            f'[[damper_test]]\nname = "{stem}"\nfile = "{stem}.csv"\n'
            'force_channel = "force"\ndisplacement_channel = "displacement"\n'
            f"amplitude_mm = {amp * 1e3:g}\nfrequency_hz = {freq:g}\n"
            f'segmentation = "schedule"\ncurrents_a = [{", ".join(f"{lv:g}" for lv in levels)}]\n'
            f"schedule_s = [{', '.join(sched)}]\n"
            + ('temperature_channel = "oil"\n' if oil_c else "")
        )
    (root / "campaign.toml").write_text("\n".join(text))
    return root


def test_records_that_disagree_are_named_with_their_temperatures(tmp_path):
    # the 10 mm case run cold: 15 % more viscous force than the two warm ones
    oil = {"2mm_5Hz": 31.0, "5mm_3Hz": 30.2, "10mm_2Hz": 18.4}
    cold = {"10mm_2Hz": 1.15}
    store = tmp_path / "c.h5"
    run_ingest(_one_campaign(tmp_path, "c", [0.0], _eq11_at, oil_c=oil, gain=cold), store)
    res = identify_damper(store, model="eq11")
    (w,) = [w for w in res.warnings if "disagree" in w]
    assert "10mm_2Hz 1" in w and "% more force" in w
    assert "(temperatures 10mm_2Hz 18.4 °C, 5mm_3Hz 30.2 °C, 2mm_5Hz 31.0 °C;" in w
    # the report's damper table gives each record's temperature beside its floor
    html = write_report(store, tmp_path / "c.html").html.read_text()
    assert "<th>temperature [°C]</th>" in html
    assert re.search(r">10mm_2Hz</td>(<td>[^<]*</td>){3}<td>18\.4</td>", html)
    # a model fitted to the warm cases, applied to the cold one
    warm = tmp_path / "warm.h5"
    two = CASES[:2]
    run_ingest(_one_campaign(tmp_path, "warm", [0.0], _eq11_at, cases=two, oil_c=oil), warm)
    identify_damper(warm, model="eq11")
    test = tmp_path / "cold.h5"
    run_ingest(
        _one_campaign(tmp_path, "cold", [0.0], _eq11_at, CASES[2:], oil_c=oil, gain=cold), test
    )
    (w,) = [w for w in predict_damper(warm, test).warnings if "disagree" in w]
    assert "(temperatures 10mm_2Hz 18.4 °C, 5mm_3Hz 30.2 °C, 2mm_5Hz 31.0 °C;" in w


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("predict")
    store = tmp / "train.h5"
    run_ingest(_one_campaign(tmp, "train", [0.0, 0.5, 1.0], _eq11_at), store)
    res = identify_damper(store, model="eq11", holdout=("10mm_2Hz",))
    return tmp, store, res


def test_holdout_is_never_fitted_and_is_predicted(trained):
    _, _, res = trained
    for f in res.fits:
        assert set(f.record_nrmse) == {"2mm_5Hz", "5mm_3Hz"}
        assert set(f.heldout_nrmse) == {"10mm_2Hz"}
        assert f.heldout_nrmse["10mm_2Hz"] < 0.03  # Eq. 11 truth: predicted to the noise
    assert set(res.heldout[0.5]) == {"10mm_2Hz"}
    rec = json.loads(json.dumps(res.to_json()))
    assert rec["model_class"] == "eq11" and rec["level_unit"] == "A"
    assert set(rec["candidates"]["0.5"]) == {"eq11"}


def test_predict_names_a_record_whose_force_fades(trained):
    tmp, model_store, _ = trained
    test_store = tmp / "fading.h5"
    fade = {"5mm_3Hz": -0.06}  # 6 % less force at the end of each level's 12 periods
    run_ingest(_one_campaign(tmp, "fading", [0.5], _eq11_at, fade=fade, cycles=12), test_store)
    res = predict_damper(model_store, test_store)
    got = {r.name: r.force_fade for r in res.records}
    # its steady window holds 9 whole periods of the 12: their first to last is 8 of them
    assert got["5mm_3Hz"] == pytest.approx(-0.06 * 8 / 12, abs=0.003)
    assert abs(got["2mm_5Hz"]) < 0.005 and abs(got["10mm_2Hz"]) < 0.005
    (w,) = [w for w in res.warnings if "not in a steady state" in w]
    assert w.startswith("0.5 A: the force at peak speed changes over the record's periods")
    assert "5mm_3Hz -4.1 %" in w


def test_predict_other_currents_warns_outside_the_range(trained):
    tmp, model_store, _ = trained
    test_store = tmp / "test.h5"
    run_ingest(_one_campaign(tmp, "test", [0.25, 0.75, 1.4], _eq11_at), test_store)
    res = predict_damper(model_store, test_store)
    assert {(r.name, r.level) for r in res.records} == {
        (n, lv) for n in ("2mm_5Hz", "5mm_3Hz", "10mm_2Hz") for lv in (0.25, 0.75, 1.4)
    }
    inside = [r for r in res.records if r.level < 1.0]
    # the level-dependent model interpolates parameters linear in current
    assert max(r.nrmse for r in inside) < 0.05
    outside = [w for w in res.warnings if "outside the model's identified range" in w]
    assert len(outside) == 3 and all("1.4 A" in w for w in outside)
    with h5py.File(test_store) as h5:
        g = h5["prediction/damper"]
        assert "2mm_5Hz_0.25A_predicted_force" in g
        assert json.loads(g.attrs["json"])["model"]["class"] == "eq11"
    proc = _vscreen(
        "predict",
        "--target",
        "damper",
        "--model",
        str(model_store),
        "--store",
        str(test_store),
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert set(out) >= {"target", "model", "records", "worst_nrmse", "warnings"}
    assert set(out["records"][0]) >= {
        "name",
        "current_a",
        "nrmse",
        "peak_force_error_n",
        "n_samples",
    }


def test_predict_gives_each_record_its_agreement_with_the_training_records(trained):
    tmp, model_store, _ = trained

    def hotter(level):  # 15 % less force: what a warmer fluid or another session shows
        m = _eq11_at(level)
        return dataclasses.replace(m, gamma=m.gamma / 1.15, c=m.c / 1.15)

    for name, model_at in (("same", _eq11_at), ("hotter", hotter)):
        store = tmp / f"{name}.h5"
        run_ingest(_one_campaign(tmp, name, [0.5], model_at), store)
        res = predict_damper(model_store, store)
        floors = [r.agreement_floor for r in res.records]
        disagree = [w for w in res.warnings if w.startswith("0.5 A: the records disagree")]
        if name == "same":
            assert max(floors) < 0.03 and not disagree
        else:
            assert min(floors) > 0.05 and len(disagree) == 3 and "% less force" in disagree[0]


def test_predict_warns_where_a_record_leaves_the_rates_and_speeds_fitted(trained):
    tmp, model_store, _ = trained  # fitted to 2 mm / 5 Hz and 5 mm / 3 Hz: 1.8-2.0 m/s^2
    cases = ((0.010, 0.5), (0.001, 15.0), (0.004, 3.0), (0.008, 3.0))
    store = tmp / "rates.h5"
    run_ingest(_one_campaign(tmp, "rates", [0.5], _eq11_at, cases), store)
    res = predict_damper(model_store, store)
    by_name = {r.name: r for r in res.records}
    for amp, freq in cases:
        r = by_name[f"{amp * 1e3:g}mm_{freq:g}Hz"]
        assert r.reversal_acceleration == pytest.approx((2 * np.pi * freq) ** 2 * amp, rel=0.05)
        assert r.peak_speed == pytest.approx(2 * np.pi * freq * amp, rel=0.02)
    rate = [w for w in res.warnings if "its force at the reversals is predicted at a rate" in w]
    assert sorted(w.split()[0] for w in rate) == ["10mm_0.5Hz", "1mm_15Hz"]
    faster = [w for w in res.warnings if "beyond the velocities it was identified on" in w]
    assert [w.split()[0] for w in faster] == ["8mm_3Hz"]  # 151 mm/s; fitted up to 94


def test_leave_one_out_over_cases_at_other_rates_tells_a_rate_dependent_damper(tmp_path):
    """Spencer's truth (its hysteresis partly in the dashpots): auto finds it from three
    cases that reverse at one acceleration too, but cases at other rates (0.4, 2 and
    9 m/s^2) show how badly the rate-free classes extrapolate, as the identify warning
    says."""
    truth = _models()[2]
    scores = {}
    for name, cases in (
        ("one_rate", CASES),  # 2.0 / 1.8 / 1.6 m/s^2, the UTFSM cases
        ("rates", ((0.002, 5.0), (0.010, 1.0), (0.001, 15.0))),
    ):
        store = tmp_path / f"{name}.h5"
        run_ingest(_one_campaign(tmp_path, name, [0.5], lambda level: truth, cases), store)
        res = identify_damper(store, model="auto", workers=1)
        assert res.model_class == "spencer"
        assert ("eq11play" in res.scores) == (name == "rates")
        rate_warned = any(
            w.startswith("the damper cases reverse at about one") for w in res.warnings
        )
        assert rate_warned == (name == "one_rate")
        scores[name] = res.scores
    ratio = {k: v["eq11tanh"] / v["spencer"] for k, v in scores.items()}
    assert ratio["rates"] > 2 * ratio["one_rate"]


def test_auto_on_eq11_truth_keeps_eq11_or_what_reduces_to_it(trained):
    _, store, _ = trained
    res = identify_damper(store, model="auto")
    # its cases reverse at one rate (the UTFSM strokes and frequencies): no play tried
    assert set(res.scores) == set(CLASS_IDS) - {"eq11play"}
    assert res.model_class == "eq11"  # the richer classes tie: the simpler is kept
    assert all(set(c) == set(res.scores) for c in res.candidates.values())


@pytest.mark.slow
def test_auto_on_one_record_compares_classes_by_bic_over_one_effective_count():
    """One training record: no leave-one-out, so BIC, over one n_eff for all classes.
    As measured on a passive dyno record (eq11tanh truth, 2684 samples): eq11play's
    RMS 0.09 % lower with two more parameters, its residuals' n_eff 1.5 % higher. Over
    each fit's own n_eff its BIC came out 135 lower, and it won."""
    from types import SimpleNamespace

    from vscreen.pipeline.identify import _choose

    def fit(chi2, n_eff, k):
        return SimpleNamespace(
            chi2=chi2, n=2684, n_eff=n_eff, nvarys=k, parameters=dict.fromkeys(range(k)),
            holdout_nrmse={},
        )  # fmt: skip

    fits = {"eq11tanh": fit(1.3449e-5, 2600.0, 7), "eq11play": fit(1.3426e-5, 2640.0, 9)}
    own = {
        k: f.n_eff * np.log(f.chi2 / f.n) + len(f.parameters) * np.log(f.n_eff)
        for k, f in fits.items()
    }
    assert own["eq11play"] < own["eq11tanh"] - 100  # the artefact
    for k, f in fits.items():
        f.bic = own[k]
    chosen, scores, score = _choose({0.0: fits}, ("eq11tanh", "eq11play"))
    assert (chosen, score) == ("eq11tanh", "BIC")
    assert scores["eq11play"] - scores["eq11tanh"] == pytest.approx(
        2600 * np.log(1.3426 / 1.3449) + 2 * np.log(2600), rel=1e-9
    )


def test_run_on_the_real_campaign_chooses_a_class_and_reports_the_agreement(tmp_path):
    raw = Path(__file__).resolve().parents[1] / "sample_data" / "mts_utfsm"
    out = tmp_path / "out"
    proc = _vscreen("run", str(raw), "--out", str(out), "--model", "auto", "--json")
    assert proc.returncode == 0, proc.stderr
    ident = json.loads(proc.stdout)["stages"]["identify_damper"]
    assert ident["requested"] == "auto" and ident["model_class"] in {"eq11tanh", "spencer"}
    assert ident["scores"][ident["model_class"]] < ident["scores"]["eq11"]
    assert ident["score"] == "leave-one-out NRMSE"  # three cases: not a BIC
    # three cases reversing at one rate: the play is left out, and said so
    assert "eq11play" not in ident["scores"]
    assert any(w.startswith("auto left out eq11play") for w in ident["warnings"])
    assert any(w.startswith("0 A: the records disagree") for w in ident["warnings"])
    # at 0 A, the first level of each file, every case's force fades by 3-7 % within
    # its 2-5 s; at 0.25-1 A it changes by less than 2.5 %
    fade = ident["force_fade"]
    assert all(-0.08 < d < -0.025 for d in fade["0.0"].values()) and len(fade["0.0"]) == 3
    assert all(abs(d) < 0.025 for lv in ("0.25", "0.5", "0.75", "1.0") for d in fade[lv].values())
    (w,) = [w for w in ident["warnings"] if "not in a steady state" in w]
    assert w.startswith("0 A: the force at peak speed changes over the record's periods")
    page = (out / "report.html").read_text()
    assert "agreement floor" in page and "Damper model classes tried" in page
    assert "<th>force change over the record</th>" in page
    assert _vscreen("run", str(raw), "--model", "kwok").stderr.startswith("error: --model 'kwok'")


@pytest.mark.slow
def test_auto_finds_a_play_from_cases_at_several_rates_and_predicts_other_currents(tmp_path):
    """A play truth (share 0.3, 0.3 mm) tested at 0.4 / 2 / 9 m/s^2 reversals: auto tries
    eq11play, chooses it, and its level-dependent form predicts 0.25 and 0.75 A. The
    yield is 40 um, as in the UTFSM fits, so the plateau stands apart from it (with a
    yield of 0.2 mm, near the play, eq11tanh follows within auto's 0.5 % tie)."""

    def truth(level):
        bw = from_invariants(level, f_h=150 + 900 * level, x_y=4e-5, r=0.3, c=900 + 600 * level)
        base = BoucWenTanhParams(bw=bw, f_v=100.0 + 100.0 * level, v_v=0.02)
        return BoucWenPlayParams(base=base, share=0.3, gap=3e-4)

    rates = ((0.002, 5.0), (0.010, 1.0), (0.001, 15.0))
    store = tmp_path / "train.h5"
    run_ingest(_one_campaign(tmp_path, "train", [0.0, 0.5, 1.0], truth, rates), store)
    res = identify_damper(store, model="auto")
    assert res.model_class == "eq11play" and "eq11play" in res.scores
    for fit in res.fits:
        assert fit.values["play_gap"] == pytest.approx(3e-4, rel=0.15)
    test = tmp_path / "test.h5"
    run_ingest(_one_campaign(tmp_path, "test", [0.25, 0.75], truth, rates), test)
    pred = predict_damper(store, test)
    assert pred.worst_nrmse < 0.05


@pytest.mark.slow
def test_eq11play_on_the_real_campaign_fits_the_plateau_after_the_reversals(tmp_path):
    """The UTFSM cases at 0.25-1 A: one play width at every level, and the issue's bar
    (train <= 6 %, each case <= 8 % from the other two), which the other classes miss on
    the 2 mm / 5 Hz case (8.1-10.8 %)."""
    store = tmp_path / "c.h5"
    run_ingest(Path(__file__).resolve().parents[1] / "sample_data" / "mts_utfsm", store)
    res = identify_damper(store, model="eq11play")
    for fit in res.fits:
        if fit.current_a >= 0.25:
            assert 2.5e-4 < fit.values["play_gap"] < 4e-4
            assert max(fit.record_nrmse.values()) <= 0.06
            assert max(fit.holdout_nrmse.values()) <= 0.08


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--model", "kwok"],
            "--model 'kwok': expected auto or one of eq11, eq11tanh, spencer, eq11play",
        ),
        (["--holdout", "nope"], "--holdout nope: no such damper case"),
    ],
)
def test_cli_identify_errors(trained, args, message):
    _, store, _ = trained
    proc = _vscreen("identify", "--target", "damper", "--store", str(store), *args)
    assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr


def test_predict_without_a_model_is_one_line(tmp_path, trained):
    tmp, _, _ = trained
    store = tmp / "bare.h5"
    run_ingest(_one_campaign(tmp_path, "bare", [0.0], _eq11_at), store)
    proc = _vscreen("predict", "--target", "damper", "--model", str(store), "--store", str(store))
    assert proc.returncode == 2 and "no identified damper model" in proc.stderr


def _spencer_of(bw, c1=1e8):
    """Spencer's model in its Eq. (11) limit (c1 -> inf, k0 = k1 = 0) for an Eq. (11) model."""
    from vscreen.model.boucwen import invariants

    inv = invariants(bw)
    r, a = inv["shape"], 1 / inv["yield_displacement_m"]
    return SpencerParams(
        current=bw.current, alpha=inv["hysteretic_force_n"], c0=bw.c, c1=c1, A=a,
        gamma=a / (1 + r), beta=r * a / (1 + r),
    )  # fmt: skip


@pytest.mark.parametrize("control", ["1A", "semi"])
def test_simulator_runs_every_class(control):
    import dataclasses as dc

    from vscreen.model.params import ModelParams
    from vscreen.model.simulator import Scenario, simulate

    base = ModelParams()
    d = base.damper
    sc = Scenario(kind="nominal", control=control, t_nominal=1.0, t_preroll=1.0, dalpha=-2.356)
    ref = simulate(base, sc).damper_force[:, :, 0]
    tanh0 = dc.replace(
        base,
        damper=dc.replace(
            d, lb=BoucWenTanhParams(bw=d.lb, f_v=0.0), ub=BoucWenTanhParams(bw=d.ub, f_v=0.0)
        ),
    )
    np.testing.assert_array_equal(simulate(tanh0, sc).damper_force[:, :, 0], ref)
    limit = dc.replace(base, damper=dc.replace(d, lb=_spencer_of(d.lb), ub=_spencer_of(d.ub)))
    f = simulate(limit, sc).damper_force[:, :, 0]
    assert np.max(np.abs(f - ref)) < 0.01 * np.max(np.abs(ref))

    def play(share, gap):
        lb, ub = (BoucWenPlayParams(base=BoucWenTanhParams(bw=m, f_v=0.0), share=share, gap=gap)
                  for m in (d.lb, d.ub))  # fmt: skip
        return simulate(dc.replace(base, damper=dc.replace(d, lb=lb, ub=ub)), sc)

    np.testing.assert_allclose(play(0.3, 0.0).damper_force[:, :, 0], ref, rtol=1e-9, atol=1e-6)
    # a play of 1.8 mm, about half the piston's stroke, holds 30 % of the force after each
    # reversal; the simulator's force is the offline model's along the same piston motion
    r = play(0.3, 1.8e-3)
    f = r.damper_force[:, :, 0]
    assert np.all(np.isfinite(f)) and np.max(np.abs(f - ref)) > 0.05 * np.max(np.abs(ref))
    k = 2 if control == "1A" else 0
    x, v = r.piston[:, k, 0], r.piston[:, k, 1]
    model = r.params.damper.ub if control == "1A" else r.params.damper.lb
    off = damper_response(model, x, v, 1 / r.params.fs)
    bound = r.damper_force[:, k, 3 if control == "1A" else 2]
    tail = slice(x.size // 2, None)  # past the offline model's start from rest
    assert np.max(np.abs(off[tail] - bound[tail])) < 1e-3 * np.max(np.abs(bound))
    # a saturating viscous term adds force where the piston moves slowly, none at rest
    more = dc.replace(
        base,
        damper=dc.replace(
            d, lb=BoucWenTanhParams(bw=d.lb, f_v=50.0), ub=BoucWenTanhParams(bw=d.ub, f_v=50.0)
        ),
    )
    r = simulate(more, sc)
    assert np.all(np.isfinite(r.damper_force[:, :, 0]))
    assert np.mean(np.abs(r.damper_force[:, :, 2])) > np.mean(
        np.abs(simulate(base, sc).damper_force[:, :, 2])
    )


def test_validation_takes_the_chosen_class_as_its_bounds(trained, tmp_path):
    import shutil

    from vscreen.model.params import BoucWenTanhParams as Tanh
    from vscreen.pipeline.validate import validation_params

    _, store, _ = trained
    copy = tmp_path / "c.h5"
    shutil.copy(store, copy)
    res = identify_damper(copy, model="eq11tanh")
    params, prov, _ = validation_params(copy)
    assert isinstance(params.damper.lb, Tanh) and isinstance(params.damper.ub, Tanh)
    assert params.damper.ub == res.fits[-1].model
    assert prov["damper_ub"] == "identified at 1 A (eq11tanh)"


def test_level_model_keeps_forces_monotone():
    from types import SimpleNamespace

    from vscreen.identification.bw_fit import current_model

    def level(cur, fh):
        values = {"hysteretic_force": fh, "yield_displacement": 1e-4, "shape": 0.3}
        values |= {"viscous": 900.0}
        return SimpleNamespace(
            current_a=cur,
            model_class="eq11",
            parameters={k: SimpleNamespace(value=v) for k, v in values.items()},
        )

    # a dip at the middle level (noise): the quadratic would fall then rise
    coeffs = current_model([level(0.0, 100.0), level(0.5, 60.0), level(1.0, 1000.0)])
    grid = np.linspace(0, 1, 51)
    assert np.all(np.diff(np.polyval(coeffs["hysteretic_force"], grid)) >= 0)
    # a quadratic that is monotone is kept
    coeffs = current_model([level(0.0, 100.0), level(0.5, 400.0), level(1.0, 1000.0)])
    assert len(coeffs["hysteretic_force"]) == 3
