"""The validation stage: the trajectory controller in simulation (Sec. 3.4, 4.1-4.4).

With the identified models — and Table 1 for whatever the store does not
identify, said so in the result's provenance and warnings — this simulates
the passive suspension (no dampers, 0 A, 1 A: Fig. 18-19), active control
(Fig. 22-23) and semi-active control over a sweep of Delta alpha (Fig. 24-28,
Table 2), and computes the frequency response (Fig. 12), the dissipative
domain (Fig. 21), the motor torque curve (Fig. 4) and the spectrogram of the
measured averaged horizontal acceleration (Fig. 6). Results go to
``validation`` in the campaign store (rewritten atomically).

The simulations are independent; they run through a
:class:`concurrent.futures.Executor` — local processes by default, or a Dask
distributed client's executor to take them to a cluster.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses as dc
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.signal import spectrogram

from vscreen.identification.screen_fit import with_fitted
from vscreen.model.boucwen import DISSIPATIVE_UNITS, dissipative_domain
from vscreen.model.errors import MissingDependencyError, VscreenError
from vscreen.model.frequency import LinearMode, frequency_response, linear_modes, nominal_point
from vscreen.model.metrics import mse_ft, mse_ft_max
from vscreen.model.motor import motor_torque_curve
from vscreen.model.params import ModelParams
from vscreen.model.records import JsonRecord
from vscreen.model.screen import DAMPER_NAMES
from vscreen.model.simulator import Scenario, simulate, steady_state
from vscreen.pipeline.h5store import (
    StoreError,
    input_warnings,
    open_campaign,
    read_record,
    read_state,
    rewrite_group,
    store_machine,
    write_dataset,
)
from vscreen.pipeline.identify import DamperIdentification, ScreenIdentification
from vscreen.pipeline.workers import process_pool

__all__ = [
    "ACTIVE_DALPHA",
    "Case",
    "SEMI_DALPHA",
    "SchedulerError",
    "ValidationResult",
    "run_case",
    "run_validation",
    "validation_is_current",
    "validation_params",
]

PI = math.pi
ACTIVE_DALPHA = (0.0, PI / 4, PI, 5 * PI / 4)
"""Delta alpha of the active-control cases, Fig. 22-23 [rad]."""
SEMI_DALPHA = tuple(-PI + k * PI / 4 for k in range(8))
"""Delta alpha of the semi-active cases and of Table 2, -pi to 3/4 pi [rad]."""
FINE_STEPS = 32
"""Points of the semi-active J_TL sweep over [-pi, pi) (Fig. 26); it contains SEMI_DALPHA."""
T_NOMINAL = 6.0
"""Nominal phase of the controlled cases [s]; the metrics use its last 3 s."""


@dataclass(frozen=True)
class Case:
    """One simulation of the validation: scenario kind, damper mode and Delta alpha."""

    group: str
    kind: str
    control: str
    dalpha: float = 0.0

    @property
    def name(self) -> str:
        if self.group == "passive":
            return self.control
        return f"{self.dalpha / PI:+.4f}pi"


def run_case(params: ModelParams, case: Case) -> dict:
    """Simulate one case and reduce it to what the report needs (picklable).

    ``full`` cases keep x_s, z_s over the whole run (envelopes, Fig. 18);
    ``nominal`` ones the last 3 s: J_TL (Eq. 14), two periods of trajectory,
    and per damper MSE_FT, its worst case (Eq. 15's normalisation) and 0.3 s
    of F_mr, F_alg and the bounds (Fig. 27-28).
    """
    sc = Scenario(
        kind=case.kind,
        control=case.control,
        dalpha=case.dalpha,
        t_nominal=20.0 if case.kind == "full" else T_NOMINAL,
    )
    res = simulate(params, sc)
    ss = steady_state(res, window=3.0)
    out = {
        "case": case,
        "j_tl": ss.j_tl,
        "amplitude_x_mm": ss.amplitude_x_mm,
        "amplitude_z_mm": ss.amplitude_z_mm,
        "frequency_hz": ss.exciter_frequency_hz,
    }
    sl = res.window(*ss.t_window)
    x, z = res.X[sl, 0], res.X[sl, 1]
    period = int(round(params.fs / ss.exciter_frequency_hz))
    out["trajectory"] = np.stack([x[-2 * period :] - x.mean(), z[-2 * period :] - z.mean()])
    if case.kind == "full":
        out["time"] = res.t
        out["x_s"] = res.X[:, 0] - res.X[0, 0]
        out["z_s"] = res.X[:, 1] - res.X[0, 1]
        out["t_on"], out["t_off"] = res.t_on, res.t_off
    if case.control in ("semi", "active"):
        f = res.damper_force[sl]
        out["mse_ft"] = np.array([mse_ft(f[:, j, 0], f[:, j, 1]) for j in range(4)])
        out["mse_ft_max"] = np.array(
            [mse_ft_max(f[:, j, 1], f[:, j, 2], f[:, j, 3], period) for j in range(4)]
        )
        out["forces"] = np.ascontiguousarray(f[-int(0.3 * params.fs) :].transpose(1, 2, 0))
    return out


def _frequency_task(params: ModelParams, control: str, frequencies, f_nominal: float):
    return control, frequency_response(params, frequencies, f_nominal, control=control)


@dataclass(frozen=True)
class ValidationResult(JsonRecord):
    """What the validation stage did (the ``validation`` record); arrays are in the store."""

    store: Path
    model: ModelParams
    """The model validated: identified values where the store has them, the base elsewhere."""
    provenance: dict[str, str]
    j_tl: dict[float, float]
    """Semi-active J_TL (Eq. 14) by Delta alpha [rad]."""
    table2: list[dict[str, float]]
    """Table 2: ``dalpha_rad`` and J_FT (Eq. 15) per damper (names of DAMPER_NAMES)."""
    passive: dict[str, dict[str, float]]
    """Per damper mode (none, 0A, 1A): j_tl, amplitude_x_mm, amplitude_z_mm, frequency_hz."""
    active: dict[float, dict[str, float]]
    """Per Delta alpha [rad]: j_tl, amplitude_x_mm, amplitude_z_mm, frequency_hz."""
    mse_ft_max: float
    """Eq. (15)'s normalisation: the worst clipped desired force's MSE [N^2]."""
    warnings: tuple[str, ...]
    seconds: float
    stage: str = "validate"
    modes: dict[str, LinearMode] = field(default_factory=dict)
    """Linear modes of the validated model (python-control), beside Fig. 12's peaks."""
    nominal: dict[str, float] = field(default_factory=dict)
    """The validated model in nominal operation with no dampers (its ``frequency_hz``,
    ``amplitude_x_mm``, ``amplitude_z_mm``): where Fig. 12 is normalised and Fig. 21's
    dissipative domain is drawn (the paper's 19.2 Hz and 18.85 Hz, 1.8 mm are its
    screen's)."""


IDENTIFICATION_GROUPS = ("identification/screen", "identification/damper")
"""The records the validation's model comes from."""


def validation_params(
    store: Path, base: ModelParams | None = None
) -> tuple[ModelParams, dict[str, str], list[str]]:
    """The model to validate: identified values where the store has them, ``base`` elsewhere.

    Returns the parameters, the provenance of each replaced group of
    parameters, and warnings naming what fell back to ``base`` (Table 1).
    """
    params = base or store_machine(store)[0]
    with open_campaign(store) as h5:
        screen = read_record(h5, IDENTIFICATION_GROUPS[0], ScreenIdentification)
        damper = read_record(h5, IDENTIFICATION_GROUPS[1], DamperIdentification)
    prov, warnings = {}, []
    if screen:
        params = with_fitted(params, {k: p.value for k, p in screen.parameters.items()})
        prov.update({k: "identified (vscreen identify --target screen)" for k in screen.parameters})
    else:
        warnings.append("screen not identified: suspension and motor friction from Table 1")
    bounds = damper.bounds() if damper else None
    if damper and damper.level_unit != "A":
        bounds = None
        warnings.append(
            "damper identified against a voltage: the paper's controller bounds are currents,"
            " 0 A / 1 A from Table 1"
        )
    if bounds:
        lo, hi = bounds
        params = dc.replace(params, damper=dc.replace(params.damper, lb=lo.model, ub=hi.model))
        prov["damper_lb"] = f"identified at {lo.current_a:g} A ({lo.model_class})"
        prov["damper_ub"] = f"identified at {hi.current_a:g} A ({hi.model_class})"
        if (lo.current_a, hi.current_a) != (0.0, 1.0):
            warnings.append(
                f"damper bounds identified at {lo.current_a:g} A and {hi.current_a:g} A,"
                " not at 0 A and 1 A"
            )
    elif not damper or damper.level_unit == "A":
        warnings.append("damper not identified at two current levels: 0 A / 1 A from Table 1")
    return params, prov, warnings


def _cases(fine_steps: int) -> list[Case]:
    if fine_steps % 8:
        raise ValueError(
            f"fine_steps: must be a multiple of 8 (to contain pi/4 steps), got {fine_steps}"
        )
    fine = tuple(-PI + 2 * PI * k / fine_steps for k in range(fine_steps))
    return [
        *(Case("passive", "full", c) for c in ("none", "0A", "1A")),
        *(Case("active", "nominal", "active", d) for d in ACTIVE_DALPHA),
        *(Case("semi", "nominal", "semi", d) for d in fine),
    ]


def _spectrogram(store: Path):
    """Spectrogram of the first screen run's averaged horizontal acceleration (Fig. 6)."""
    with open_campaign(store) as h5:
        runs = h5.get("screen_runs")
        if runs is None or not len(runs):
            return None
        name = next(iter(runs))
        g = runs[name]
        acc = g["averaged/acc_x"][...]
        fs = float(g.attrs["sample_rate_hz"])
    f, t, sxx = spectrogram(acc, fs=fs, nperseg=int(fs), noverlap=int(0.75 * fs))
    keep = f <= 100.0
    return name, f[keep], t, sxx[keep]


class SchedulerError(VscreenError, ConnectionError):
    """The Dask scheduler named by ``--scheduler`` cannot be reached."""


@contextlib.contextmanager
def _executor(executor: cf.Executor | None, scheduler: str | None):
    """The executor to run the cases on: the given one, a Dask client's, or local processes."""
    if executor is not None:
        yield executor
        return
    if not scheduler:
        with process_pool() as pool:
            yield pool
        return
    try:
        from distributed import Client
    except ImportError:
        raise MissingDependencyError(
            "--scheduler needs Dask distributed: pip install 'vscreen[dask]'"
        ) from None
    try:
        client = Client(scheduler, timeout=15)
    except (OSError, TimeoutError) as exc:
        raise SchedulerError(
            f"--scheduler {scheduler}: cannot reach the Dask scheduler ({exc}); "
            "start one (dask scheduler) or leave --scheduler out to run locally"
        ) from None
    try:
        yield client.get_executor()
    finally:
        client.close()


def _simulate_all(params, cases, executor, frequencies, progress):
    """The nominal point, then every case and the three frequency responses, through
    the executor.

    The nominal point first (milliseconds): the frequency responses are normalised
    there. Then the frequency responses: each takes as long as a dozen cases, and
    started last they would leave the other workers idle at the end.
    """
    nominal = executor.submit(nominal_point, params).result()
    f_nom = nominal.exciter_frequency_hz
    futures = [
        executor.submit(_frequency_task, params, c, frequencies, f_nom)
        for c in ("none", "0A", "1A")
    ]
    futures += [executor.submit(run_case, params, c) for c in cases]
    if progress:
        progress(0, len(futures))
    for k, _ in enumerate(cf.as_completed(futures)):
        if progress:
            progress(k + 1, len(futures))
    freq = dict(f.result() for f in futures[:3])
    outs = [f.result() for f in futures[3:]]
    return outs, freq, nominal


def _is_table2(dalpha: float) -> bool:
    return any(abs(dalpha - d) < 1e-9 for d in SEMI_DALPHA)


def _table2(semi: list[dict]) -> tuple[list[dict[str, float]], float]:
    """Eq. (15) over the semi-active cases: J_FT per damper, normalised by the worst
    clipped desired force over the Table 2 configurations and dampers.

    Adds ``j_ft`` to each case; returns Table 2 and the normalisation [N^2].
    """
    table_cases = [o for o in semi if _is_table2(o["case"].dalpha)]
    mse_max = max(float(o["mse_ft_max"].max()) for o in table_cases)
    for o in semi:
        o["j_ft"] = 1.0 - o["mse_ft"] / mse_max
    rows = [
        {"dalpha_rad": o["case"].dalpha, **dict(zip(DAMPER_NAMES, o["j_ft"].tolist(), strict=True))}
        for o in table_cases
    ]
    return rows, mse_max


SUMMARY = ("j_tl", "amplitude_x_mm", "amplitude_z_mm", "frequency_hz")


def _write_case(g, group: str, o: dict) -> None:
    cg = g.create_group(f"{group}/{o['case'].name}")
    cg.attrs.update(
        dalpha_rad=o["case"].dalpha,
        control=o["case"].control,
        **{k: o[k] for k in SUMMARY},
    )
    write_dataset(cg, "trajectory", o["trajectory"], "m", "x_s, z_s over two nominal periods")
    if "x_s" in o:
        cg.attrs["t_on_s"], cg.attrs["t_off_s"] = o["t_on"], o["t_off"]
        write_dataset(cg, "time", o["time"], "s", "time from the first sample")
        write_dataset(cg, "x_s", o["x_s"], "m", "x_s from the static equilibrium")
        write_dataset(cg, "z_s", o["z_s"], "m", "z_s from the static equilibrium")
    if "forces" in o:
        write_dataset(
            cg,
            "forces",
            o["forces"],
            "N",
            "damper x (F_mr, F_alg, F_lb 0 A, F_ub 1 A) x last 0.3 s; dampers "
            + ", ".join(DAMPER_NAMES),
        )
        write_dataset(cg, "mse_ft", o["mse_ft"], "1", "Eq. (15) per damper")
    if "j_ft" in o:
        write_dataset(cg, "j_ft", o["j_ft"], "1", "Eq. (15) per damper")


def _write_curves(g, params: ModelParams, freq: dict, spec, nominal: dict[str, float]) -> None:
    """Frequency response (Fig. 12), dissipative domain (Fig. 21) at the nominal point,
    motor curve (Fig. 4), spectrogram (Fig. 6)."""
    fg = g.create_group("frequency_response")
    for control, fr in freq.items():
        cg = fg.create_group(control)
        cg.attrs["f_nominal_hz"] = fr.f_nominal
        cg.attrs["resonance_json"] = json.dumps(fr.resonance_hz)
        write_dataset(cg, "frequency", fr.frequency_hz, "Hz", "exciter frequency")
        write_dataset(cg, "normalised", fr.normalised, "1", "A/A_n of x_s, z_s, phi_s")
    dd = g.create_group("dissipative_domain")
    # the piston's motion in nominal operation: the exciter's frequency, the riddle's
    # mean amplitude (a circular trajectory: both axes alike)
    f_dd = nominal["frequency_hz"]
    a_dd = 0.5e-3 * (nominal["amplitude_x_mm"] + nominal["amplitude_z_mm"])
    dd.attrs.update(frequency_hz=f_dd, amplitude_m=a_dd)
    domain = dissipative_domain(params.damper.lb, params.damper.ub, f_dd, a_dd)
    for key, arr in domain.items():
        write_dataset(dd, key, arr, DISSIPATIVE_UNITS[key], f"{key}, one steady cycle (Fig. 21)")
    mg = g.create_group("motor_curve")
    speed = np.linspace(0.0, params.motor.f_m0, 501)
    write_dataset(mg, "speed", speed, "Hz", "motor speed")
    write_dataset(mg, "torque", motor_torque_curve(params.motor, speed), "N m", "Eq. (1), Kloss")
    if spec is not None:
        name, f, t, sxx = spec
        sg = g.create_group("spectrogram")
        sg.attrs["run"] = name
        write_dataset(sg, "frequency", f, "Hz", "1-s Hann segments, 75 % overlap")
        write_dataset(sg, "time", t, "s", "segment centres")
        write_dataset(sg, "psd", sxx, "(m/s^2)^2/Hz", "averaged horizontal acceleration")


def run_validation(
    store: str | Path = "campaign.h5",
    base: ModelParams | None = None,
    executor: cf.Executor | None = None,
    scheduler: str | None = None,
    progress=None,
    command: str = "",
    fine_steps: int = FINE_STEPS,
    frequencies=None,
) -> ValidationResult:
    """Simulate every validation case and write the ``validation`` group of the store.

    Parameters
    ----------
    store : campaign store (after ingest; identification optional)
    base : parameters for whatever is not identified (Table 1 by default)
    executor : where the simulations run; local processes when None
    scheduler : address of a Dask scheduler (``tcp://host:8786``); its
        client's executor is used (needs ``vscreen[dask]``)
    progress : optional callable(done, total)
    fine_steps : points of the semi-active sweep over [-pi, pi), a multiple of 8
    frequencies : exciter frequencies of the frequency response [Hz] (default grid when None)
    """
    store = Path(store)
    t0 = time.perf_counter()
    read = read_state(store, IDENTIFICATION_GROUPS)
    params, prov, warnings = validation_params(store, base)
    warnings = [*input_warnings(store), *warnings]
    cases = _cases(fine_steps)
    with _executor(executor, scheduler) as ex:
        outs, freq, nom = _simulate_all(params, cases, ex, frequencies, progress)
    nominal = {
        "frequency_hz": nom.exciter_frequency_hz,
        "amplitude_x_mm": nom.amplitude_x_mm,
        "amplitude_z_mm": nom.amplitude_z_mm,
    }
    by_group: dict[str, list[dict]] = {"passive": [], "active": [], "semi": []}
    for o in outs:
        by_group[o["case"].group].append(o)
    table2, mse_max = _table2(by_group["semi"])
    result = ValidationResult(
        store=store,
        model=params,
        provenance=prov,
        j_tl={o["case"].dalpha: o["j_tl"] for o in by_group["semi"]},
        table2=table2,
        passive={o["case"].control: {k: o[k] for k in SUMMARY} for o in by_group["passive"]},
        active={o["case"].dalpha: {k: o[k] for k in SUMMARY} for o in by_group["active"]},
        mse_ft_max=mse_max,
        warnings=tuple(warnings),
        seconds=time.perf_counter() - t0,
        modes=linear_modes(params),
        nominal=nominal,
    )
    spec = _spectrogram(store)
    with rewrite_group(store, "validation", result, command, read) as g:
        for group, items in by_group.items():
            for o in items:
                _write_case(g, group, o)
        _write_curves(g, params, freq, spec, nominal)
    return result


def validation_is_current(store: str | Path, base: ModelParams | None = None) -> bool:
    """Whether the store's validation was run with the model the store now identifies."""
    params, _, _ = validation_params(Path(store), base)
    with open_campaign(store) as h5:
        try:
            stored = read_record(h5, "validation", ValidationResult)
        except StoreError:  # written by another version: not current
            return False
    return stored is not None and stored.model == params
