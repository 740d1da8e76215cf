"""The ``simulate`` stage: run a scenario, store it in HDF5, summarise it."""

from __future__ import annotations

import json
import math
import platform
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path

from vscreen.model.params import ModelParams
from vscreen.model.screen import DAMPER_NAMES
from vscreen.model.simulator import (
    Scenario,
    SimulationResult,
    SteadyState,
    simulate,
    steady_state,
)
from vscreen.pipeline.h5store import vscreen_version, write_dataset, write_store
from vscreen.pipeline.paramfile import dumps, load_params

__all__ = ["SimulationRun", "run_simulation", "write_simulation"]


@dataclass(frozen=True)
class SimulationRun:
    """What ``vscreen simulate`` did: the result, its summary and what was written."""

    result: SimulationResult
    summary: SteadyState
    store: Path | None = None

    def to_json(self) -> dict:
        """The ``--json`` record (SI-derived units named in the keys)."""
        rec = asdict(self.summary)
        rec["t_window"] = list(rec["t_window"])
        sc = self.result.scenario
        rec.update(
            scenario=sc.kind,
            control=sc.control,
            dalpha_rad=sc.dalpha,
            duration_s=float(self.result.t[-1]),
            samples=int(self.result.t.size),
            t_motor_on_s=self.result.t_on,
            t_motor_off_s=self.result.t_off,
            warnings=list(self.result.warnings),
            store=str(self.store) if self.store else None,
        )
        return rec


def write_simulation(
    result: SimulationResult, path: Path, summary: SteadyState | None = None, command: str = ""
) -> None:
    """Write a simulation to HDF5 atomically; layout in ``docs/simulation-store.md``."""
    with write_store(Path(path)) as h5:
        h5.attrs["vscreen_version"] = vscreen_version()
        h5.attrs["created_utc"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
        h5.attrs["python"] = platform.python_version()
        h5.attrs["command"] = command
        h5.attrs["kind"] = "simulation"
        h5.attrs["scenario_json"] = json.dumps(asdict(result.scenario))
        h5.attrs["params_toml"] = dumps(result.params)
        h5.attrs["warnings_json"] = json.dumps(list(result.warnings))
        for key in ("t_on", "t_off", "t_stop"):
            value = getattr(result, key)
            h5.attrs[key + "_s"] = math.nan if value is None else value
        h5.attrs["sample_rate_hz"] = result.params.fs
        if summary is not None:
            h5.attrs["summary_json"] = json.dumps(asdict(summary))
        write_dataset(h5, "time", result.t, "s", "time from the first sample")
        g = h5.create_group("riddle")
        names = (("x_s", "m"), ("z_s", "m"), ("phi_s", "rad"))
        for k, (name, unit) in enumerate(names):
            write_dataset(g, name, result.X[:, k], unit, f"{name} of the riddle's centre of mass")
            write_dataset(g, name + "_dot", result.X[:, 4 + k], unit + "/s", f"rate of {name}")
            write_dataset(
                g, name + "_ddot", result.qdd[:, k], unit + "/s^2", f"acceleration of {name}"
            )
        g = h5.create_group("exciter")
        write_dataset(g, "alpha_e", result.X[:, 3], "rad", "exciter angle relative to the riddle")
        write_dataset(g, "speed", result.exciter_speed, "rad/s", "alpha_e_dot + phi_s_dot")
        write_dataset(g, "motor_speed", result.motor_speed, "rad/s", "alpha_m_dot, Sec. 2.1")
        write_dataset(
            g,
            "motor_torque_kloss",
            result.motor_torque[:, 0],
            "N m",
            "electromagnetic torque, Eq. (1)",
        )
        write_dataset(
            g, "motor_torque", result.motor_torque[:, 1], "N m", "net torque M_m = Kloss - friction"
        )
        g = h5.create_group("sensors/averaged")
        ax, az = result.point_acceleration(result.params.l_a, result.params.h_a)
        g.attrs["l_m"], g.attrs["h_m"] = result.params.l_a, result.params.h_a
        write_dataset(g, "acc_x", ax, "m/s^2", "horizontal acceleration at (l_a, h_a), Eq. (9)")
        write_dataset(g, "acc_z", az, "m/s^2", "vertical acceleration at (l_a, h_a), Eq. (9)")
        dg = h5.create_group("dampers")
        for j, name in enumerate(DAMPER_NAMES):
            g = dg.create_group(name)
            g.attrs["axis"] = "x" if j % 2 == 0 else "z"
            f = result.damper_force[:, j]
            write_dataset(g, "force", f[:, 0], "N", "actual damper force on the riddle, F_mr")
            write_dataset(g, "desired", f[:, 1], "N", "controller force F_alg, Eq. (12)")
            write_dataset(g, "lower_bound_0A", f[:, 2], "N", "0 A Bouc-Wen force, Eq. (11)")
            write_dataset(g, "upper_bound_1A", f[:, 3], "N", "1 A Bouc-Wen force, Eq. (11)")
            write_dataset(
                g,
                "piston_displacement",
                result.piston[:, j, 0],
                "m",
                "along the damper axis, from the zero pose",
            )
            write_dataset(g, "piston_velocity", result.piston[:, j, 1], "m/s", "v_mr of Eq. (11)")


def run_simulation(
    params_file: Path | None = None,
    scenario: Scenario | None = None,
    output: Path | None = None,
    params: ModelParams | None = None,
    command: str = "",
) -> SimulationRun:
    """Load parameters, simulate, summarise, and optionally store.

    Parameters
    ----------
    params_file : TOML parameter file; Table 1 when None (or ``params`` given)
    scenario : what to run (the 28-s paper scenario by default)
    output : HDF5 file to write
    command : command line recorded in the store
    """
    if params is None:
        params = load_params(params_file) if params_file else ModelParams()
    result = simulate(params, scenario or Scenario())
    summary = steady_state(result)
    if output is not None:
        write_simulation(result, output, summary, command)
    return SimulationRun(result=result, summary=summary, store=output)
