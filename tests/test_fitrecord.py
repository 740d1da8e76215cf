"""The one fit record (issue 9): flags, covariance, JSON round trips, the defects it fixed."""

from __future__ import annotations

import dataclasses as dc
import json
import math
import sys
from types import SimpleNamespace

import numpy as np
import pytest
import typer

from vscreen.identification.bw_fit import DamperRecordData, current_model, fit_bouc_wen
from vscreen.identification.fitrecord import (
    POORLY_DETERMINED,
    FitResult,
    covariance,
    fit_parameters,
    jackknife_stderr,
    nrmse,
    residual_statistics,
    with_case_stderr,
)
from vscreen.identification.screen_fit import ScreenFit, combine_runs
from vscreen.model.boucwen import bw_response, from_invariants, model_at_current
from vscreen.model.errors import MissingDependencyError, VscreenError
from vscreen.model.params import ModelParams
from vscreen.pipeline.h5store import StoreError


def _flags(value, lower, upper, stderr=1e-3, scale=None):
    params, warnings = fit_parameters(
        ["p"],
        [value],
        [stderr],
        units=["N"],
        lower=[lower],
        upper=[upper],
        initial=[1.0],
        scale=None if scale is None else [scale],
    )
    return params["p"], warnings


def test_at_bound_fires_for_a_bound_at_zero():
    # the old tolerance, 1e-6 * |bound|, was 0 for a bound at 0 and could never fire
    p, warnings = _flags(0.0, 0.0, 2e4)
    assert p.at_bound and not p.determined
    assert "stuck at its bound" in warnings[0]
    p, _ = _flags(1e-3, 0.0, 2e4)  # 1e-3 of 2e4 N: at the bound, within 1e-6 of the width
    assert p.at_bound
    p, _ = _flags(0.5, 0.0, 2e4)
    assert not p.at_bound


def test_one_rule_for_poorly_determined():
    p, _ = _flags(1.0, -10, 10, stderr=POORLY_DETERMINED * 0.99)
    assert p.determined
    p, w = _flags(1.0, -10, 10, stderr=POORLY_DETERMINED * 1.01)
    assert not p.determined and "poorly determined" in w[0]
    # a parameter that may well be zero is judged against the scale given
    p, _ = _flags(0.01, -10, 10, stderr=0.05, scale=1.0)
    assert p.determined
    p, _ = _flags(1.0, -10, 10, stderr=math.inf)
    assert not p.determined


def test_covariance_of_a_linear_fit_matches_the_textbook():
    rng = np.random.default_rng(1)
    x = np.linspace(0, 1, 200)
    X = np.column_stack([np.ones_like(x), x])
    y = X @ [2.0, -1.0] + rng.normal(0, 0.1, x.size)
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    r = X @ beta - y
    s2 = float(r @ r) / (x.size - 2)
    cov, se, corr = covariance(X, s2, x.size, x.size)
    np.testing.assert_allclose(cov, s2 * np.linalg.inv(X.T @ X), rtol=1e-12)
    np.testing.assert_allclose(np.diag(corr), 1.0)
    # correlated residuals: half the independent points, sqrt(2) the error
    _, se2, _ = covariance(X, s2, x.size, x.size / 2)
    np.testing.assert_allclose(se2, se * math.sqrt(2))
    _, se3, corr3 = covariance(np.zeros((5, 2)), 1.0, 5, 5)
    assert np.all(np.isinf(se3)) and np.all(np.isnan(corr3))


def test_nrmse_definition():
    m = np.array([1.0, 3.0, 1.0, 3.0])  # mean 2, RMS about the mean 1
    assert nrmse(m + 0.5, m) == pytest.approx(0.5)
    stats = residual_statistics(np.full(4, 0.5), np.full(4, 0.5), m, 4.0, 1)
    assert stats["nrmse"] == pytest.approx(0.5) and stats["rms"] == pytest.approx(0.5)
    assert stats["aic"] == pytest.approx(4 * math.log(0.25) + 2)


def _record(model, f=3.0, a=5e-3, fs=1000.0, seconds=2.0, name="r"):
    t = np.arange(int(seconds * fs)) / fs
    x = a * np.sin(2 * np.pi * f * t)
    v = a * 2 * np.pi * f * np.cos(2 * np.pi * f * t)
    force, _ = bw_response(model, np.r_[x[: int(fs / f)], x], np.r_[v[: int(fs / f)], v], 1 / fs)
    return DamperRecordData(name, x, v, force[int(fs / f) :], 1 / fs, int(fs / f))


@pytest.fixture(scope="module")
def small_fit():
    truth = from_invariants(1.0, 800.0, 4e-4, -0.6, 900.0)
    recs = [_record(truth, 3.0, 5e-3, name="a"), _record(truth, 8.0, 2e-3, name="b")]
    return fit_bouc_wen(recs, 1.0, maxiter=20), truth


def test_damper_fit_is_a_fit_record(small_fit):
    fit, truth = small_fit
    assert isinstance(fit, FitResult)
    assert fit.parameters["hysteretic_force"].value == pytest.approx(800.0, rel=1e-3)
    assert fit.nrmse < 1e-3 and set(fit.record_nrmse) == {"a", "b"}
    assert fit.names == ("hysteretic_force", "yield_displacement", "shape", "viscous")
    assert fit.correlation.shape == (4, 4)
    text = fit.fit_report()
    for part in ("[[Fit Statistics]]", "[[Variables]]", "hysteretic_force:", "init ="):
        assert part in text
    assert all(p.initial > 0 or p.name == "shape" for p in fit.parameters.values())


def test_records_round_trip_through_json(small_fit):
    fit, _ = small_fit
    text = json.dumps(fit.to_json())
    back = type(fit).from_json(json.loads(text))
    assert back.model == fit.model
    assert back.parameters == fit.parameters
    np.testing.assert_array_equal(back.correlation, fit.correlation)
    assert back.to_json() == fit.to_json()


def test_free_n_survives_the_current_dependent_model():
    # three levels fitted with n free: the current model carries n (it fell back to 2)
    def level(cur, n):
        names = {"hysteretic_force": 100 + 500 * cur, "yield_displacement": 1e-3, "shape": -0.5}
        names |= {"viscous": 500.0, "n": n}
        return SimpleNamespace(
            current_a=cur,
            model_class="eq11",
            parameters={k: SimpleNamespace(value=v) for k, v in names.items()},
        )

    coeffs = current_model([level(0.0, 1.5), level(0.5, 1.6), level(1.0, 1.7)])
    assert "n" in coeffs
    assert model_at_current(coeffs, 0.25).n == pytest.approx(1.55)
    coeffs.pop("n")
    assert model_at_current(coeffs, 0.25).n == 2.0


def _run_fit(f_alpha_m_initial, at_bound=False):
    params, _ = fit_parameters(
        ["k_sx", "k_sz", "c_xs", "c_zs", "c_phi", "f_phi", "f_alpha_m"],
        [45e3, 57e3, 800.0, 800.0, 31.0, 1.4, 6.72 if at_bound else 2.2],
        [100.0, 100.0, 10.0, 10.0, 0.5, 0.1, 0.01],
        units=["N/m", "N/m", "N s/m", "N s/m", "N m s/rad", "N m", "N m"],
        lower=[15e3, 19e3, 267.0, 267.0, 10.3, 0.47, f_alpha_m_initial / 3],
        upper=[135e3, 171e3, 2400.0, 2400.0, 93.0, 4.2, f_alpha_m_initial * 3],
        initial=[45e3, 57e3, 800.0, 800.0, 31.0, 1.4, f_alpha_m_initial],
    )
    stats = dict(n=10, n_eff=10.0, rms=0.1, nrmse=0.1, chi2=0.1, aic=0.0, bic=0.0)
    return ScreenFit(
        parameters=params,
        correlation=np.eye(7),
        **stats,
        success=True,
        message="",
        nfev=1,
        t_on=0.5,
        t_off=22.0,
        params=ModelParams(),
        cost=0.1,
    )


def test_combined_screen_bounds_are_the_runs_bounds():
    # the runs' f_alpha_m bounds are around each run's motor-only estimate (2.0, 2.24):
    # the combined record reports those, not bounds around Table 1
    combined, _ = combine_runs({"a": _run_fit(2.0), "b": _run_fit(2.24)})
    fam = combined["f_alpha_m"]
    assert fam.lower == pytest.approx(2.0 / 3) and fam.upper == pytest.approx(2.24 * 3)
    assert fam.initial == pytest.approx(2.12)
    combined, warnings = combine_runs({"a": _run_fit(2.24, at_bound=True), "b": _run_fit(2.24)})
    assert combined["f_alpha_m"].at_bound and any("f_alpha_m" in w for w in warnings)


def test_missing_dask_is_a_dependency_error(monkeypatch, tmp_path):
    from vscreen.pipeline.validate import _executor

    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(MissingDependencyError, match=r"vscreen\[dask\]") as exc:
        with _executor(None, "tcp://127.0.0.1:1"):
            pass
    assert not isinstance(exc.value, StoreError)


def test_only_the_projects_errors_are_one_line(capsys):
    from vscreen.cli.main import user_errors

    @user_errors
    def mistake():
        raise VscreenError("campaign.toml: key x: bad")

    @user_errors
    def bug():
        raise ValueError("a bug")

    with pytest.raises(typer.Exit) as exit_:
        mistake()
    assert exit_.value.exit_code == 2
    assert capsys.readouterr().err == "error: campaign.toml: key x: bad\n"
    with pytest.raises(ValueError, match="a bug"):
        bug()


def test_jackknife_stderr_of_leave_one_case_out_refits():
    # three refits at 1, 2, 3: sqrt(2/3 * ((1-2)^2 + 0 + (3-2)^2)) = sqrt(4/3)
    se = jackknife_stderr([{"a": 1.0, "b": 5.0}, {"a": 2.0, "b": 5.0}, {"a": 3.0}])
    assert se == {"a": pytest.approx(math.sqrt(4 / 3))}


def test_a_parameter_the_cases_move_is_not_determined_by_them():
    params, _ = fit_parameters(
        ["c", "k", "force_offset"],
        [1000.0, 400.0, 2.0],
        [10.0, 20.0, 0.1],
        units=["N s/m", "N/m", "N"],
        lower=[0.0, 0.0, -100.0],
        upper=[1e5, 1e5, 100.0],
        initial=[1.0, 1.0, 0.0],
    )
    stats = dict(n=10, n_eff=10.0, rms=1.0, nrmse=0.1, chi2=1.0, aic=0.0, bic=0.0, nfev=1)
    fit = FitResult(parameters=params, correlation=np.eye(3), success=True, message="", **stats)
    folds = [{"c": 990.0, "k": 100.0, "force_offset": 20.0}, {"c": 1010.0, "k": 700.0}]
    assert with_case_stderr(fit, folds) is fit  # two cases: no case standard error
    folds[1]["force_offset"] = 0.0
    folds.append({"c": 1000.0, "k": 400.0, "force_offset": -20.0})
    out = with_case_stderr(fit, folds, "1 A: ", ("force_offset",))
    c, k, f0 = (out.parameters[n] for n in ("c", "k", "force_offset"))
    assert c.determined and c.case_stderr == pytest.approx(math.sqrt(2 / 3 * 200.0))
    assert not k.determined and k.case_stderr > 100 and k.stderr == 20.0
    assert f0.determined  # a load cell's offset may differ between cases: not judged
    (w,) = out.warnings
    assert w.startswith("1 A: k moves by 87% between the fits that leave one case out")
    assert "(case standard error 346 N/m, against 20 from the residuals)" in w
    # a value of zero moves by an amount, not a share
    zero = dc.replace(fit, parameters={**params, "k": dc.replace(params["k"], value=0.0)})
    (w,) = with_case_stderr(zero, folds, skip=("force_offset",)).warnings
    assert "k moves by 346 N/m about 0 between" in w
