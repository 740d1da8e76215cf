"""Tier 2: suspension and motor parameters recovered from the twin's run-down."""

from __future__ import annotations

import dataclasses as dc
import json
import math
import subprocess
import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

import h5py
import pytest

from vscreen.identification.screen_fit import fit_screen, fitted_value
from vscreen.model.params import ModelParams
from vscreen.model.simulator import Scenario, simulate, steady_state
from vscreen.pipeline.ingest import run_ingest

TWIN = Path(__file__).resolve().parents[1] / "sample_data" / "twin"
# the issue's tolerances; c_phi like the other dampings; f_phi (dry friction, the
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
# one run of the shipped twin, its whole log: k_sx +0.23 %, k_sz 0.0 %, c_xs +0.16 %,
# c_zs +0.33 %, c_phi +1.0 %, f_phi -2.8 %, f_alpha_m 0.0 %; tolerances about three
# standard errors of one run
FITTED_TOL = {
    "k_sx": 0.01,
    "k_sz": 0.01,
    "c_xs": 0.05,
    "c_zs": 0.03,
    "c_phi": 0.10,
    "f_phi": 0.20,
    "f_alpha_m": 0.01,
}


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


def test_declared_switch_times_are_used(run1, monkeypatch):
    """The manifest's motor times reach the fit and are replayed as they are (issue 12):
    a phase match would move them by up to half a turn where the model is off. The
    least squares are cut to one evaluation: what is checked is the plumbing."""
    import vscreen.identification.screen_fit as sf

    real = sf.least_squares
    monkeypatch.setattr(sf, "least_squares", lambda *a, **kw: real(*a, **kw | {"max_nfev": 1}))
    assert run1["declared"] == pytest.approx(run1["truth"], abs=1e-6)
    declared = (run1["declared"][0] + 0.004, run1["declared"][1] - 0.002)  # off the phase
    fit = _fit(ModelParams(), run1, switch=declared)
    assert (fit.t_on, fit.t_off) == declared


def _moved_switch_off(monkeypatch, run1, off_ms: float) -> float:
    """The motor-only fit's switch-off moved ``off_ms`` from the truth, as a start's
    replay unlike the screen biases it (the kink itself left where it is): the
    moved time [s]."""
    import vscreen.identification.screen_fit as sf

    real = sf.fit_motor_friction
    moved = run1["truth"][1] + off_ms / 1000
    monkeypatch.setattr(
        sf, "fit_motor_friction", lambda *a, **kw: dc.replace(real(*a, **kw), t_off=moved)
    )
    return moved


@pytest.mark.parametrize("off_ms", [-20.0, 15.0])
def test_an_estimated_switch_offs_freedom_is_in_the_standard_errors(run1, monkeypatch, off_ms):
    """A switch-off the campaign does not declare is estimated from the speed's kink
    and held there, and that estimate can be biased (screen G of benchmarks/screens:
    16 ms early, f_alpha_m -1.2 % at 3.3 of its standard errors): its column in the
    covariance takes it into the standard errors. The twin's run 1, its estimate
    moved ``off_ms`` from the truth and held (no second bias measurement): every
    parameter within three standard errors (f_alpha_m +0.78 %, 3.5 of them with the
    switch-off declared there, 2.7 with its column), and the switch-off's own
    standard error covers the move."""
    moved = _moved_switch_off(monkeypatch, run1, off_ms)
    fit = _fit(ModelParams(), run1, switch=(run1["declared"][0], None), rebias=False)
    assert fit.t_off == moved
    # the same fit with that switch-off declared: the same values, its own errors
    declared = _fit(ModelParams(), run1, switch=(run1["declared"][0], moved))
    true = ModelParams()
    assert declared.t_off_stderr is None
    assert abs(off_ms / 1000) < 3 * fit.t_off_stderr
    for name, p in fit.parameters.items():
        assert abs(p.value - fitted_value(true, name)) < 3 * p.stderr, name
        assert p.stderr >= declared.parameters[name].stderr, name


def test_a_switch_off_biased_by_the_start_is_measured_again_on_the_fit(run1, monkeypatch):
    """The kink's bias is measured on the replay of the start's suspension, and a
    start unlike the screen biases it (screen G's run 3: 16 ms early). Measured
    again on the identified suspension, the switch-off comes back, and the fit is
    finished there: the twin's run 1, its estimate moved 20 ms early."""
    _moved_switch_off(monkeypatch, run1, -20.0)
    fit = _fit(ModelParams(), run1, switch=(run1["declared"][0], None))
    assert fit.t_off == pytest.approx(run1["truth"][1], abs=2e-3)
    assert fit.values["f_alpha_m"] == pytest.approx(ModelParams().motor.f_alpha_m, rel=0.005)


SCREENS = Path(__file__).resolve().parents[1] / "benchmarks" / "screens"
ISSUE12_TOL = {"k_sx": 0.01, "k_sz": 0.01, "c_xs": 0.05, "c_zs": 0.05, "c_phi": 0.10}
ISSUE12_TOL |= {"f_phi": 0.15, "f_alpha_m": 0.02}


def _unlike_twin(raw: Path, seed: int, params: Path, sensors: Path, runs) -> None:
    """A twin campaign of another screen, as ``vscreen twin --params --sensors`` writes
    it, its manifest cut to the screen runs ``runs``."""
    import tomli_w

    proc = subprocess.run(
        [sys.executable, "-m", "vscreen.cli.main", "twin", str(raw), "--seed", str(seed),
         "--params", str(params), "--sensors", str(sensors)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    doc = tomllib.loads((raw / "campaign.toml").read_text())
    doc["screen_run"] = [r for r in doc["screen_run"] if r["name"] in runs]
    (raw / "campaign.toml").write_text(tomli_w.dumps(doc))


@pytest.mark.slow
def test_a_screen_unlike_table1_from_table1_starts(tmp_path):
    """Screen B of benchmarks/screens: a light riddle, soft horizontally, stiff
    vertically (pitch mode above z), the exciter high; three sensors of its own
    layout mounted at -20, 75 and 10 deg; a pitch passage of ~1 deg. Written by
    ``vscreen twin --params --sensors`` (its machine in the manifest), identified
    from Table 1's suspension: issue 12's tolerances, switch times within 5 ms
    (run3's are not declared)."""

    from vscreen.pipeline.identify import identify_screen
    from vscreen.pipeline.paramfile import load_params

    raw = tmp_path / "raw"
    # run1 (times declared) and run3 (not): one fit each, in parallel on two cores
    _unlike_twin(raw, 5, SCREENS / "b.toml", SCREENS / "b_sensors.toml", ("run1", "run3"))
    (raw / "screen" / "run2.csv.gz").unlink()
    truth = load_params(SCREENS / "b.toml")
    store = tmp_path / "c.h5"
    ingested = run_ingest(raw, store)
    # angled sensors, turning with the riddle: no mounting or gravity complaint
    assert not [w for w in ingested.warnings if "mount" in w or "gravity" in w]
    with h5py.File(raw / "truth" / "truth.h5", "r") as h5:
        g = h5["screen_runs/run1"]
        passage = g["phi_s"][...][g["t"][...] > g.attrs["t_off_s"]]
        assert abs(passage - g["phi_s"][0]).max() > math.radians(0.9)
        times = {n: (r.attrs["t_on_s"], r.attrs["t_off_s"]) for n, r in h5["screen_runs"].items()}
    res = identify_screen(store)  # the store's machine; Table 1's suspension as start
    for name, rel in ISSUE12_TOL.items():
        assert res.parameters[name].value == pytest.approx(fitted_value(truth, name), rel=rel)
    for name, fit in res.runs.items():
        assert fit.t_on == pytest.approx(times[name][0], abs=5e-3), name
        assert fit.t_off == pytest.approx(times[name][1], abs=5e-3), name


def _one_run_alone(tmp_path: Path, seed: int, params: Path, sensors: Path, run: str = "run1"):
    """Another screen's twin, one run alone identified from Table 1's suspension: the
    identification and the twin's folder."""
    from vscreen.pipeline.identify import identify_screen

    raw = tmp_path / "raw"
    _unlike_twin(raw, seed, params, sensors, (run,))
    store = tmp_path / "c.h5"
    run_ingest(raw, store)
    return identify_screen(store), raw


def _recovered_from_one_run(tmp_path: Path, seed: int, params: Path, sensors: Path) -> None:
    """Another screen's twin, its run 1 alone identified from Table 1's suspension:
    issue 12's tolerances."""
    from vscreen.pipeline.paramfile import load_params

    res, _ = _one_run_alone(tmp_path, seed, params, sensors)
    truth = load_params(params)
    for name, rel in ISSUE12_TOL.items():
        assert res.parameters[name].value == pytest.approx(fitted_value(truth, name), rel=rel)


@pytest.mark.slow
def test_a_heavy_screen_with_a_long_run_down_and_close_modes(tmp_path):
    """Screen E of benchmarks/screens (logged at 1 kHz here, 2 kHz there): 240 kg on
    110 and 160 kN/m, its x, z and pitch modes at 4.2, 5.3 and 6.0 Hz, a 29 Hz
    exciter that runs down for 14 s and passes them 11 s after switch-off. The fit
    matched the 7 s after switch-off, which left the passages out: k_sx +22 %.
    From Table 1's suspension, one run: issue 12's tolerances."""
    import tomli_w

    doc = tomllib.loads((SCREENS / "e.toml").read_text()) | {"fs": 1000.0}
    (tmp_path / "e.toml").write_text(tomli_w.dumps(doc))
    _recovered_from_one_run(tmp_path, 8, tmp_path / "e.toml", SCREENS / "e_sensors.toml")


@pytest.mark.slow
def test_a_light_screen_that_rings_after_each_passage(tmp_path):
    """Screen F of benchmarks/screens: 40 kg on stiff springs, modes at 7.9, 9.2 and
    11.1 Hz, a 24 Hz exciter through a 2:1 belt, three sensors. Once the exciter has
    run down through a mode the riddle rings as strongly as it is forced and the
    speed estimate reads its ringing (0.3-10 Hz) where the exciter turns at 10 Hz: the
    friction was fitted to that too and the passages timed on it, and Table 1's
    c_phi and f_phi start the search in a box whose lower bounds lie above the
    truth's: this run came back k_sx -12 %, k_sz -14 %, f_alpha_m +8 %, its cost 53
    times the truth's. From Table 1's suspension, one run: issue 12's tolerances."""
    _recovered_from_one_run(tmp_path, 4, SCREENS / "f.toml", SCREENS / "f_sensors.toml")


@pytest.mark.slow
def test_a_heavy_slow_screen_whose_modes_lie_under_the_high_pass(tmp_path):
    """Screen G of benchmarks/screens: 600 kg on springs 1.8 m apart, x and z modes
    at 2.6 and 3.1 Hz (under the 4 Hz high-pass), pitch at 7.6 Hz, a 12.3 Hz exciter,
    four sensors at 500 Hz; run 3 alone, whose switch times are not declared. Table 1's
    damping coefficients damp this riddle's pitch at 0.005 (truth 0.044) and the fit
    from there ended at k_sz -82 %, c_phi -77 %; the switch-off line reached into the
    pitch passage's bend (-71 ms). From Table 1's suspension and its damping ratios:
    the well-determined parameters within issue 12's tolerances, all seven within
    three standard errors, the switch-off within issue 12's 5 ms and three of its
    standard errors (its bias measured on the start's replay put it 16 ms early,
    f_alpha_m -1.2 % at 3.3 of its standard errors; measured again on the identified
    suspension's, -2.1 ms, f_alpha_m -0.27 %)."""
    from vscreen.pipeline.paramfile import load_params

    res, raw = _one_run_alone(tmp_path, 9, SCREENS / "g.toml", SCREENS / "g_sensors.toml", "run3")
    truth = load_params(SCREENS / "g.toml")
    for name in ("k_sz", "c_phi", "f_alpha_m"):
        assert res.parameters[name].value == pytest.approx(
            fitted_value(truth, name), rel=ISSUE12_TOL[name]
        )
    for name, p in res.parameters.items():
        assert abs(p.value - fitted_value(truth, name)) < 3 * p.stderr, name
    with h5py.File(raw / "truth" / "truth.h5", "r") as h5:
        t_off = h5["screen_runs/run3"].attrs["t_off_s"]
    fit = res.runs["run3"]
    assert fit.t_off == pytest.approx(t_off, abs=5e-3)
    assert abs(fit.t_off - t_off) < 3 * fit.t_off_stderr


@pytest.mark.slow
def test_a_log_stopped_before_the_switch_off_leaves_that_run_out(tmp_path, crop_log):
    """A run whose log ends in the nominal phase has no run-down to fit: the screen is
    identified from the other runs, with a warning naming it, where identify refused
    the campaign."""
    import shutil

    from vscreen.pipeline.identify import identify_screen

    raw = tmp_path / "raw"
    shutil.copytree(TWIN, raw, ignore=shutil.ignore_patterns("damper", "truth"))
    crop_log(raw / "screen" / "run1.csv.gz", 0, 17000)  # 17 s: the switch-off is at 22 s
    man = raw / "campaign.toml"
    text = man.read_text().split("[[damper_test]]")[0]
    man.write_text(text.replace("motor_off_s = 22.0\n", "", 1))
    store = tmp_path / "c.h5"
    run_ingest(raw, store)
    res = identify_screen(store)
    assert set(res.runs) == {"run2", "run3"}
    hits = [w for w in res.warnings if w.startswith("run run1: no run-down")]
    assert len(hits) == 1 and "identified from run2, run3" in hits[0]
    truth = ModelParams().screen
    for name in ("k_sx", "k_sz"):
        assert res.parameters[name].value == pytest.approx(getattr(truth, name), rel=TOL[name])
    with h5py.File(store, "r") as h5:
        assert set(h5["identification/screen/runs"]) == {"run2", "run3"}


def _run1_cut(tmp_path: Path, crop_log, cut: int) -> Path:
    """A store of the twin's run 1 alone, its log begun ``cut`` samples (ms) in, its
    rest window after the run-down."""
    import shutil

    raw = tmp_path / "raw"
    shutil.copytree(TWIN, raw, ignore=shutil.ignore_patterns("damper", "truth", "run2*", "run3*"))
    rows = crop_log(raw / "screen" / "run1.csv.gz", cut)
    man = raw / "campaign.toml"
    end = (rows - 1) / 1000.0
    man.write_text(
        man.read_text().split("[[screen_run]]")[0]
        + '[[screen_run]]\nname = "run1"\nfile = "screen/run1.csv.gz"\n'
        + f"rest_s = [{end - 0.5}, {end}]\n"
    )
    store = tmp_path / "c.h5"
    run_ingest(raw, store)
    return store


def _truth_switches(cut: int) -> tuple[float, float]:
    """Run 1's true switch-on and switch-off [s] in a log begun ``cut`` samples in."""
    with h5py.File(TWIN / "truth" / "truth.h5", "r") as h5:
        a = h5["screen_runs/run1"].attrs
        return a["t_on_s"] - cut / 1000.0, a["t_off_s"] - cut / 1000.0


def test_a_log_begun_after_the_start_up_is_fitted_from_its_run_down(tmp_path, crop_log):
    """A log begun with the screen already running (its rest window after the
    run-down) has no start-up to time the switch-on by: the model is switched on
    before the log and placed by the exciter phase, and the run-down identifies
    the screen as from the whole log. Identify refused such a run."""
    from vscreen.pipeline.identify import identify_screen

    cut = 4000  # 4 s: the switch-on at 0.5 s, the exciter at speed by 2 s
    res = identify_screen(_run1_cut(tmp_path, crop_log, cut))
    truth = ModelParams()
    for name in FITTED_TOL:
        assert res.parameters[name].value == pytest.approx(
            fitted_value(truth, name), rel=FITTED_TOL[name]
        ), name
    fit = res.runs["run1"]
    assert fit.t_off == pytest.approx(_truth_switches(cut)[1], abs=5e-3)
    assert fit.t_on < -5.0
    assert [w for w in res.warnings if w.startswith("run run1: its log begins after the start-up")]


@pytest.mark.parametrize("cut", [1300, 1700])
def test_a_log_begun_partway_up_the_start_up_places_its_switch_on(tmp_path, crop_log, cut):
    """A log begun 0.8 s after the switch-on (the exciter at 47 % of its speed) holds
    the ramp's end only: the line through 40-70 % of nominal put the switch-on 155 ms
    (three turns) late, which only the report's replay from rest used; begun 1.2 s
    after it (83 %), the run was taken for one begun after the start-up, its switch-on
    placed 8 s before the log. The model's start-up speed fitted to the ramp's part in
    the log places both."""
    from vscreen.pipeline.identify import identify_screen

    res = identify_screen(_run1_cut(tmp_path, crop_log, cut))
    fit = res.runs["run1"]
    t_on, t_off = _truth_switches(cut)
    assert fit.t_on == pytest.approx(t_on, abs=2e-3)
    (said,) = [w for w in res.warnings if "begins partway up the start-up" in w]
    assert f"placed {-t_on:.2f} s before the log's first sample" in said
    assert fit.t_off == pytest.approx(t_off, abs=5e-3)
    truth = ModelParams()
    for name in FITTED_TOL:
        assert res.parameters[name].value == pytest.approx(
            fitted_value(truth, name), rel=FITTED_TOL[name]
        ), name


@pytest.mark.parametrize("given_better", [False, True])
def test_a_given_start_is_tried_beside_table1s(monkeypatch, given_better):
    """A start that is not Table 1's (a parameter file's) and Table 1's suspension are
    both fitted; the lower objective goes on, with a warning where Table 1's won.
    Table 1's start alone is fitted once. The fit is a stub: this is the plumbing."""
    import vscreen.pipeline.identify as ident

    @dc.dataclass(frozen=True)
    class Stub:
        cost: float
        warnings: tuple = ()
        motor: object = None  # no motor-only fit: no switch-off to measure again

    table1_k = ModelParams().screen.k_sx
    calls = []

    def stub_fit(params, *data, **kw):
        calls.append(params.screen.k_sx)
        at_table1 = params.screen.k_sx == table1_k
        return Stub(cost=2.0 if at_table1 == given_better else 1.0)

    monkeypatch.setattr(ident, "fit_screen", stub_fit)
    runs = {"run1": (None,) * 6 + (1000.0,)}
    fits, _ = ident._fit_runs(Path("c.h5"), ModelParams(), runs, None)
    assert len(calls) == 1 and fits["run1"].warnings == ()
    given = dc.replace(ModelParams(), screen=dc.replace(ModelParams().screen, k_sx=1.3 * table1_k))
    fits, _ = ident._fit_runs(Path("c.h5"), given, runs, None)
    assert len(calls) == 3 and fits["run1"].cost == 1.0
    noted = [
        w
        for w in fits["run1"].warnings
        if "Table 1's suspension (its damping ratios on this machine) as a start" in w
    ]
    assert len(noted) == (0 if given_better else 1)


@dc.dataclass(frozen=True)
class _StubFit:
    """What identify's run refits read of a ScreenFit."""

    parameters: dict
    cost: float = 0.0
    warnings: tuple = ()
    motor: object = None


def _stub_fit(params: ModelParams, cost: float = 0.0, **values) -> _StubFit:
    """A stub fit at ``params``'s fitted values but ``values``, each with a 1 %
    standard error (c_xs 10 N s/m), in its unit."""
    from vscreen.identification.fitrecord import FitParameter
    from vscreen.identification.screen_fit import FITTED, fitted_unit

    pars = {}
    for k in FITTED:
        v = values.get(k, fitted_value(params, k))
        se = 10.0 if k == "c_xs" else 0.01 * v
        pars[k] = FitParameter(k, v, se, fitted_unit(k), v / 3, 3 * v, v, False, True)
    return _StubFit(pars, cost)


# (name, ..., declared switch times, sample rate): the stub fits read the name
STUB_RUNS = {n: (n,) + (None,) * 4 + ((0.5, 22.0), 1000.0) for n in ("run1", "run2", "run3")}


def test_runs_in_different_minima_are_refitted_from_each_other(monkeypatch):
    """Runs 1 and 3 end in another minimum (c_xs 700 against 1000: screen E, seed 31,
    from Table 1), their refits from the others' combination too; run 2 finds the
    true one. Each disagreeing run is refitted from the other solution and keeps the
    lower objective, with a warning: runs 1 and 3 come back at 1000, run 2 stays.
    The fit is a stub: this is the plumbing."""
    import vscreen.pipeline.identify as ident

    def stub_fit(params, name, *data, restart=False, coarse=False, motor=None, rebias=True):
        good = abs(params.screen.c_xs / 1000.0 - 1) < 0.05 if restart else name == "run2"
        cost = 1.0 if good else (2.0 if name == "run2" else 1.5)
        return _stub_fit(params, cost + (0.1 if coarse else 0.0), c_xs=1000.0 if good else 700.0)

    monkeypatch.setattr(ident, "fit_screen", stub_fit)
    fits, _ = ident._fit_runs(Path("c.h5"), ModelParams(), STUB_RUNS, None)
    assert {n: f.parameters["c_xs"].value for n, f in fits.items()} == dict.fromkeys(fits, 1000.0)
    for n in ("run1", "run3"):
        (said,) = [w for w in fits[n].warnings if "another minimum" in w]
        assert said.startswith("refitted from run run2's values, which end 33 % below")
    assert not [w for w in fits["run2"].warnings if "another minimum" in w]


def test_a_minimum_one_run_finds_in_the_refits_is_offered_to_the_others(monkeypatch):
    """Run 1's coarse fit from the other start lies in the true minimum's basin for
    run 1 alone; the others reach it only from run 1's refitted values, which the
    first round of refits finds: the second offers them (screen E, seed 77, from
    0.7 x truth: run 3 stayed at c_xs -25 %). The fit is a stub: the plumbing."""
    import vscreen.pipeline.identify as ident

    table1_k = ModelParams().screen.k_sx

    def stub_fit(params, name, *data, restart=False, coarse=False, motor=None, rebias=True):
        c = params.screen.c_xs
        if coarse:
            other_start = name == "run1" and params.screen.k_sx == table1_k
            c_xs, cost = (960.0, 1.2) if other_start else (700.0, 1.1)
        else:
            good = abs(c / 1000.0 - 1) < 0.01 or (name == "run1" and abs(c / 960.0 - 1) < 0.01)
            c_xs, cost = (1000.0, 1.0) if good else (700.0, 1.5)
        return _stub_fit(params, cost, c_xs=c_xs)

    monkeypatch.setattr(ident, "fit_screen", stub_fit)
    given = dc.replace(ModelParams(), screen=dc.replace(ModelParams().screen, k_sx=1.3 * table1_k))
    fits, _ = ident._fit_runs(Path("c.h5"), given, STUB_RUNS, None)
    assert {n: f.parameters["c_xs"].value for n, f in fits.items()} == dict.fromkeys(fits, 1000.0)
    for n in ("run2", "run3"):
        (said,) = [w for w in fits[n].warnings if "another minimum" in w]
        assert said.startswith("refitted from run run1's refitted values")


def test_the_progress_counts_every_fit_the_refit_of_a_moved_switch_off_too(monkeypatch):
    """Each fit is counted once, and the progress ends at its total; where measuring
    the switch-off's bias again moves it (run 2 here), the fit finished there is a
    fit of its own in the count. The fit and the new measurement are stubs."""
    import vscreen.pipeline.identify as ident

    calls = []

    def stub_fit(params, name, *data, **kw):
        calls.append(name)
        return _stub_fit(params, 1.0)

    def stub_rebias(fit, name, *data, refit):
        return refit(ModelParams(), restart=True) if name == "run2" else fit

    monkeypatch.setattr(ident, "fit_screen", stub_fit)
    monkeypatch.setattr(ident, "rebias_switch_off", stub_rebias)
    told = []
    for runs, run2_fits in ((STUB_RUNS, 1 + 2), ({"run2": STUB_RUNS["run2"]}, 1 + 1)):
        calls.clear()
        told.clear()
        ident._fit_runs(Path("c.h5"), ModelParams(), runs, lambda *c: told.append(c))
        assert all(done <= total for done, total in told)
        assert told[-1] == (len(calls), len(calls))
        assert calls.count("run2") == run2_fits  # its fits before, and the one after


def test_runs_that_still_disagree_after_the_refits_are_named():
    """Runs whose values stay more than three combined standard errors apart (one
    left in another minimum) get one warning per pair, naming the parameter
    furthest apart; runs that agree get none."""
    import vscreen.pipeline.identify as ident

    def fit(c_xs: float, k_sx: float = 45000.0):
        return _stub_fit(ModelParams(), c_xs=c_xs, k_sx=k_sx)

    fits = {"run1": fit(800.0), "run2": fit(810.0, 45500.0), "run3": fit(600.0, 46000.0)}
    said = ident._still_disagree(fits)
    assert len(said) == 2
    assert said[0].startswith(
        "runs run1 and run3 disagree on c_xs (800 and 600 N s/m, 14.1 combined"
    )
    assert said[1].startswith("runs run2 and run3 disagree on c_xs (810 and 600 N s/m,")
    assert ident._still_disagree({"run1": fit(800.0), "run2": fit(810.0)}) == []
