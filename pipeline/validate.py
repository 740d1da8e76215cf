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
import dataclasses as dc
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.signal import spectrogram

from vscreen.identification.bw_fit import dissipative_domain
from vscreen.identification.frequency import frequency_response
from vscreen.identification.metrics import mse_ft, mse_ft_max
from vscreen.identification.motor import motor_torque_curve
from vscreen.identification.params import BoucWenParams, ModelParams
from vscreen.identification.screen import DAMPER_NAMES
from vscreen.identification.simulator import Scenario, simulate, steady_state
from vscreen.pipeline.h5store import StoreError, open_campaign, rewrite_group, write_dataset

__all__ = [
    "Case",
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
SCREEN_FIELDS = ("k_sx", "k_sz", "c_xs", "c_zs", "c_phi", "f_phi")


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


def _frequency_task(params: ModelParams, control: str, frequencies=None):
    return control, frequency_response(params, frequencies, control=control)


@dataclass(frozen=True)
class ValidationResult:
    """What the validation stage did; arrays are in the store."""

    store: Path
    provenance: dict[str, str]
    j_tl: dict[float, float]
    table2: list[dict]
    passive: dict[str, dict]
    active: dict[float, dict]
    warnings: tuple[str, ...]
    seconds: float

    def to_json(self) -> dict:
        return {
            "stage": "validate",
            "store": str(self.store),
            "provenance": self.provenance,
            "j_tl": {f"{k:.6f}": v for k, v in self.j_tl.items()},
            "table2": self.table2,
            "passive": self.passive,
            "active": {f"{k:.6f}": v for k, v in self.active.items()},
            "warnings": list(self.warnings),
            "seconds": self.seconds,
        }


def _identified(h5, target: str) -> dict | None:
    key = f"identification/{target}"
    return json.loads(h5[key].attrs["json"]) if key in h5 else None


def validation_params(
    store: Path, base: ModelParams | None = None
) -> tuple[ModelParams, dict[str, str], list[str]]:
    """The model to validate: identified values where the store has them, ``base`` elsewhere.

    Returns the parameters, the provenance of each replaced group of
    parameters, and warnings naming what fell back to ``base`` (Table 1).
    """
    params = base or ModelParams()
    with open_campaign(store) as h5:
        screen = _identified(h5, "screen")
        damper = _identified(h5, "damper")
    prov, warnings = {}, []
    if screen:
        vals = {k: screen["parameters"][k]["value"] for k in SCREEN_FIELDS}
        params = dc.replace(
            params,
            screen=dc.replace(params.screen, **vals),
            motor=dc.replace(params.motor, f_alpha_m=screen["parameters"]["f_alpha_m"]["value"]),
        )
        for k in (*SCREEN_FIELDS, "f_alpha_m"):
            prov[k] = "identified (vscreen identify --target screen)"
    else:
        warnings.append("screen not identified: suspension and motor friction from Table 1")
    levels = (damper or {}).get("levels", [])
    if len(levels) >= 2:
        lo, hi = levels[0], levels[-1]

        def bw(level) -> BoucWenParams:
            b = level["bouc_wen"]
            return BoucWenParams(
                current=level["current_a"],
                **{k: float(b[k]) for k in ("alpha", "beta", "A", "gamma", "c", "n")},
            )

        params = dc.replace(params, damper=dc.replace(params.damper, lb=bw(lo), ub=bw(hi)))
        prov["damper_lb"] = f"identified at {lo['current_a']:g} A"
        prov["damper_ub"] = f"identified at {hi['current_a']:g} A"
        if (lo["current_a"], hi["current_a"]) != (0.0, 1.0):
            warnings.append(
                f"damper bounds identified at {lo['current_a']:g} A and {hi['current_a']:g} A,"
                " not at 0 A and 1 A"
            )
    else:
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
    params, prov, warnings = validation_params(store, base)
    cases = _cases(fine_steps)
    own, client = None, None
    if executor is None and scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise StoreError(
                "--scheduler needs Dask distributed: pip install 'vscreen[dask]'"
            ) from None
        try:
            client = Client(scheduler, timeout=15)
        except (OSError, TimeoutError) as exc:
            raise ConnectionError(
                f"--scheduler {scheduler}: cannot reach the Dask scheduler ({exc}); "
                "start one (dask scheduler) or leave --scheduler out to run locally"
            ) from None
        executor = client.get_executor()
    if executor is None:
        executor = own = cf.ProcessPoolExecutor(max_workers=os.cpu_count() or 1)
    try:
        futures = [executor.submit(run_case, params, c) for c in cases]
        futures += [
            executor.submit(_frequency_task, params, c, frequencies) for c in ("none", "0A", "1A")
        ]
        total = len(futures)
        for k, _ in enumerate(cf.as_completed(futures)):
            if progress:
                progress(k + 1, total)
        outs = [f.result() for f in futures[: len(cases)]]
        freq = dict(f.result() for f in futures[len(cases) :])
    finally:
        if own is not None:
            own.shutdown()
        if client is not None:
            client.close()

    by_group: dict[str, list[dict]] = {"passive": [], "active": [], "semi": []}
    for o in outs:
        by_group[o["case"].group].append(o)
    semi = by_group["semi"]
    # Eq. (15): normalise by the worst case over the Table 2 configurations and dampers
    table_cases = [o for o in semi if any(abs(o["case"].dalpha - d) < 1e-9 for d in SEMI_DALPHA)]
    mse_max = max(float(o["mse_ft_max"].max()) for o in table_cases)
    for o in semi:
        o["j_ft"] = 1.0 - o["mse_ft"] / mse_max
    table2 = [
        {"dalpha_rad": o["case"].dalpha, **dict(zip(DAMPER_NAMES, o["j_ft"].tolist(), strict=True))}
        for o in table_cases
    ]
    summary = ("j_tl", "amplitude_x_mm", "amplitude_z_mm")
    result = ValidationResult(
        store=store,
        provenance=prov,
        j_tl={o["case"].dalpha: o["j_tl"] for o in semi},
        table2=table2,
        passive={o["case"].control: {k: o[k] for k in summary} for o in by_group["passive"]},
        active={o["case"].dalpha: {k: o[k] for k in summary} for o in by_group["active"]},
        warnings=tuple(warnings),
        seconds=time.perf_counter() - t0,
    )
    spec = _spectrogram(store)
    with rewrite_group(store, "validation", result, command) as g:
        g.attrs["params_json"] = json.dumps(dc.asdict(params))
        g.attrs["mse_ft_max"] = mse_max
        for group, items in by_group.items():
            for o in items:
                cg = g.create_group(f"{group}/{o['case'].name}")
                cg.attrs.update(
                    dalpha_rad=o["case"].dalpha,
                    control=o["case"].control,
                    **{k: o[k] for k in (*summary, "frequency_hz")},
                )
                write_dataset(
                    cg, "trajectory", o["trajectory"], "m", "x_s, z_s over two nominal periods"
                )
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
        fg = g.create_group("frequency_response")
        for control, fr in freq.items():
            cg = fg.create_group(control)
            cg.attrs["f_nominal_hz"] = fr.f_nominal
            cg.attrs["resonance_json"] = json.dumps(fr.resonance_hz)
            write_dataset(cg, "frequency", fr.frequency_hz, "Hz", "exciter frequency")
            write_dataset(cg, "normalised", fr.normalised, "1", "A/A_n of x_s, z_s, phi_s")
        dd = g.create_group("dissipative_domain")
        dd.attrs.update(frequency_hz=18.85, amplitude_m=1.8e-3)
        for key, arr in dissipative_domain(params.damper.lb, params.damper.ub).items():
            unit = {"time": "s", "displacement": "m", "velocity": "m/s"}.get(key, "N")
            write_dataset(dd, key, arr, unit, f"{key}, one steady cycle (Fig. 21)")
        mg = g.create_group("motor_curve")
        speed = np.linspace(0.0, params.motor.f_m0, 501)
        write_dataset(mg, "speed", speed, "Hz", "motor speed")
        write_dataset(
            mg, "torque", motor_torque_curve(params.motor, speed), "N m", "Eq. (1), Kloss"
        )
        if spec is not None:
            name, f, t, sxx = spec
            sg = g.create_group("spectrogram")
            sg.attrs["run"] = name
            write_dataset(sg, "frequency", f, "Hz", "1-s Hann segments, 75 % overlap")
            write_dataset(sg, "time", t, "s", "segment centres")
            write_dataset(sg, "psd", sxx, "(m/s^2)^2/Hz", "averaged horizontal acceleration")
    return result


def validation_is_current(store: str | Path, base: ModelParams | None = None) -> bool:
    """Whether the store's validation was run with the model the store now identifies."""
    params, _, _ = validation_params(Path(store), base)
    with open_campaign(store) as h5:
        if "validation" not in h5:
            return False
        stored = h5["validation"].attrs.get("params_json")
    return stored == json.dumps(dc.asdict(params))
