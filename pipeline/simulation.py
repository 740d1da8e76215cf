"""The ``simulate`` stage: run a scenario, store it in HDF5, summarise it."""

from __future__ import annotations

import contextlib
import dataclasses as dc
import json
import math
import platform
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from vscreen.model.params import ModelParams, ParameterError
from vscreen.model.screen import DAMPER_NAMES
from vscreen.model.simulator import (
    Scenario,
    SimulationResult,
    SteadyState,
    simulate,
    simulate_chunks,
    steady_state,
)
from vscreen.pipeline.h5store import append_dataset, vscreen_version, write_dataset, write_store
from vscreen.pipeline.paramfile import dumps, load_params

__all__ = [
    "SimulationRun",
    "at_output_rate",
    "run_simulation",
    "stream_simulation",
    "write_simulation",
]


@dataclass(frozen=True)
class SimulationRun:
    """What ``vscreen simulate`` did: the result, its summary and what was written."""

    result: SimulationResult
    """The run, or only the part around the summary's window when it was streamed."""
    summary: SteadyState
    store: Path | None = None
    samples: int = 0
    """Samples in the whole run."""

    def to_json(self) -> dict:
        """The ``--json`` record (SI-derived units named in the keys)."""
        rec = asdict(self.summary)
        rec["t_window"] = list(rec["t_window"])
        sc = self.result.scenario
        rec.update(
            scenario=sc.kind,
            control=sc.control,
            dalpha_rad=sc.dalpha,
            duration_s=(self.samples - 1) / self.result.params.fs,
            samples=self.samples,
            sample_rate_hz=self.result.params.fs,
            t_motor_on_s=self.result.t_on,
            t_motor_off_s=self.result.t_off,
            warnings=list(self.result.warnings),
            store=str(self.store) if self.store else None,
        )
        return rec


def _series(result: SimulationResult):
    """Every time series of the store: (group, name, values, unit, description)."""
    X, f, pis = result.X, result.damper_force, result.piston
    yield "", "time", result.t, "s", "time from the first sample"
    for k, (name, unit) in enumerate((("x_s", "m"), ("z_s", "m"), ("phi_s", "rad"))):
        yield "riddle", name, X[:, k], unit, f"{name} of the riddle's centre of mass"
        yield "riddle", name + "_dot", X[:, 4 + k], unit + "/s", f"rate of {name}"
        yield "riddle", name + "_ddot", result.qdd[:, k], unit + "/s^2", f"acceleration of {name}"
    yield "exciter", "alpha_e", X[:, 3], "rad", "exciter angle relative to the riddle"
    yield "exciter", "speed", result.exciter_speed, "rad/s", "alpha_e_dot + phi_s_dot"
    yield "exciter", "motor_speed", result.motor_speed, "rad/s", "alpha_m_dot, Sec. 2.1"
    yield (
        "exciter",
        "motor_torque_kloss",
        result.motor_torque[:, 0],
        "N m",
        "electromagnetic torque, Eq. (1)",
    )
    yield (
        "exciter",
        "motor_torque",
        result.motor_torque[:, 1],
        "N m",
        "net torque M_m = Kloss - friction",
    )
    ax, az = result.point_acceleration(result.params.l_a, result.params.h_a)
    yield "sensors/averaged", "acc_x", ax, "m/s^2", "horizontal acceleration at (l_a, h_a), Eq. (9)"
    yield "sensors/averaged", "acc_z", az, "m/s^2", "vertical acceleration at (l_a, h_a), Eq. (9)"
    for j, name in enumerate(DAMPER_NAMES):
        g = f"dampers/{name}"
        yield g, "force", f[:, j, 0], "N", "actual damper force on the riddle, F_mr"
        yield g, "desired", f[:, j, 1], "N", "controller force F_alg, Eq. (12)"
        yield g, "lower_bound_0A", f[:, j, 2], "N", "0 A Bouc-Wen force, Eq. (11)"
        yield g, "upper_bound_1A", f[:, j, 3], "N", "1 A Bouc-Wen force, Eq. (11)"
        yield (
            g,
            "piston_displacement",
            pis[:, j, 0],
            "m",
            "along the damper axis, from the zero pose",
        )
        yield g, "piston_velocity", pis[:, j, 1], "m/s", "v_mr of Eq. (11)"


def _write_header(h5, result: SimulationResult, command: str) -> None:
    h5.attrs["vscreen_version"] = vscreen_version()
    h5.attrs["created_utc"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
    h5.attrs["python"] = platform.python_version()
    h5.attrs["command"] = command
    h5.attrs["kind"] = "simulation"
    h5.attrs["scenario_json"] = json.dumps(asdict(result.scenario))
    h5.attrs["params_toml"] = dumps(result.params)
    h5.attrs["sample_rate_hz"] = result.params.fs
    h5.require_group("sensors/averaged").attrs.update(
        {"l_m": result.params.l_a, "h_m": result.params.h_a}
    )
    for j, name in enumerate(DAMPER_NAMES):
        h5.require_group(f"dampers/{name}").attrs["axis"] = "x" if j % 2 == 0 else "z"


def _write_footer(h5, result: SimulationResult, summary: SteadyState | None) -> None:
    """What is known only at the end of a run: switch and stop times, warnings, summary."""
    h5.attrs["warnings_json"] = json.dumps(list(result.warnings))
    for key in ("t_on", "t_off", "t_stop"):
        value = getattr(result, key)
        h5.attrs[key + "_s"] = math.nan if value is None else value
    if summary is not None:
        h5.attrs["summary_json"] = json.dumps(asdict(summary))


def write_simulation(
    result: SimulationResult, path: Path, summary: SteadyState | None = None, command: str = ""
) -> None:
    """Write a simulation to HDF5 atomically; layout in ``docs/simulation-store.md``."""
    with write_store(Path(path)) as h5:
        _write_header(h5, result, command)
        for group, name, values, unit, doc in _series(result):
            write_dataset(h5.require_group(group) if group else h5, name, values, unit, doc)
        _write_footer(h5, result, summary)


def _append(h5, part: SimulationResult) -> None:
    """Append a part of a run to the store's (resizable) series."""
    for group, name, values, unit, doc in _series(part):
        append_dataset(h5.require_group(group) if group else h5, name, values, unit, doc)


_ARRAYS = ("t", "X", "qdd", "motor_torque", "damper_force", "piston", "p_bw")
"""The per-sample fields of a SimulationResult."""


def _concat(parts: list[SimulationResult]) -> SimulationResult:
    """One result from consecutive parts (the last part's times and warnings)."""
    joined = {k: np.concatenate([getattr(p, k) for p in parts]) for k in _ARRAYS}
    return dc.replace(parts[-1], **joined)


def _summary_window(sc: Scenario, window: float = 5.0):
    """Times [s] between which :func:`steady_state` looks, with a second's margin."""
    return sc.nominal_end - min(window, 0.5 * sc.t_nominal) - 1.0, sc.nominal_end + 1.0


def stream_simulation(
    params: ModelParams,
    scenario: Scenario,
    output: Path | None,
    command: str = "",
    chunk_s: float = 60.0,
    progress=None,
) -> tuple[SteadyState, SimulationResult, int]:
    """Simulate chunk by chunk, appending each to ``output`` (when given) as it comes.

    Memory stays that of one chunk and the summary's window, whatever the run's
    length. Returns the summary, the part of the run it was taken from (with the
    run's switch and stop times and warnings) and the number of samples.
    """
    t_a, t_b = _summary_window(scenario)
    kept: list[SimulationResult] = []
    last, samples = None, 0
    with write_store(Path(output)) if output else contextlib.nullcontext() as h5:
        for k, part in enumerate(simulate_chunks(params, scenario, chunk_s)):
            if h5 is not None:
                if k == 0:
                    _write_header(h5, part, command)
                _append(h5, part)
            sl = part.window(t_a, t_b)
            if sl.stop > sl.start:
                kept.append(_copy_part(part, sl))
            last = part
            samples += part.t.size
            if progress:
                progress(float(part.t[-1]))
        tail = dc.replace(_concat(kept), t_stop=last.t_stop, warnings=last.warnings)
        summary = steady_state(tail)
        if h5 is not None:
            _write_footer(h5, tail, summary)
    return summary, tail, samples


def _copy_part(part: SimulationResult, sl: slice) -> SimulationResult:
    return dc.replace(part, **{k: getattr(part, k)[sl].copy() for k in _ARRAYS})


def at_output_rate(params: ModelParams, output_hz: float) -> ModelParams:
    """``params`` recording at ``output_hz`` with the same integration step: the
    sampling frequency divided by a whole factor, the substeps multiplied by it."""
    factor = params.fs / output_hz if output_hz > 0 else math.nan
    if not (math.isfinite(factor) and abs(factor - round(factor)) < 1e-9 and factor >= 1):
        raise ParameterError(
            f"output rate {output_hz:g} Hz: must divide the sampling frequency "
            f"{params.fs:g} Hz by a whole number (e.g. {params.fs / 10:g} Hz)"
        )
    substeps = params.numerics.substeps * round(factor)
    if substeps > 64:
        raise ParameterError(
            f"output rate {output_hz:g} Hz: at most 64 integration steps per output sample "
            f"({params.numerics.substeps:g} per sample at {params.fs:g} Hz), i.e. at least "
            f"{params.fs * params.numerics.substeps / 64:g} Hz"
        )
    return dc.replace(
        params, fs=float(output_hz), numerics=dc.replace(params.numerics, substeps=substeps)
    )


def run_simulation(
    params_file: Path | None = None,
    scenario: Scenario | None = None,
    output: Path | None = None,
    params: ModelParams | None = None,
    command: str = "",
    keep: bool = True,
    output_hz: float | None = None,
    chunk_s: float = 60.0,
    progress=None,
) -> SimulationRun:
    """Load parameters, simulate, summarise, and optionally store.

    Parameters
    ----------
    params_file : TOML parameter file; Table 1 when None (or ``params`` given)
    scenario : what to run (the 28-s paper scenario by default)
    output : HDF5 file to write
    command : command line recorded in the store
    keep : hold the whole run in memory (``result``); otherwise it is streamed to
        ``output`` ``chunk_s`` seconds at a time (:func:`stream_simulation`)
    output_hz : record at this rate (:func:`at_output_rate`); ``params.fs`` if None
    progress : ``progress(simulated seconds, expected seconds)``, when streaming
    """
    if params is None:
        params = load_params(params_file) if params_file else ModelParams()
    if output_hz is not None:
        params = at_output_rate(params, output_hz)
    sc = scenario or Scenario()
    if keep:
        result = simulate(params, sc)
        summary = steady_state(result)
        if output is not None:
            write_simulation(result, output, summary, command)
        return SimulationRun(result=result, summary=summary, store=output, samples=result.t.size)
    total = sc.nominal_end + (sc.t_rundown_max if sc.kind == "full" else 0.0)
    summary, tail, samples = stream_simulation(
        params,
        sc,
        output,
        command,
        chunk_s,
        (lambda t: progress(min(int(t), int(total)), int(total))) if progress else None,
    )
    return SimulationRun(result=tail, summary=summary, store=output, samples=samples)
