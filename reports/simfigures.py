"""PNG figures of one simulation (``vscreen simulate --plot DIR``)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vscreen.model.screen import DAMPER_NAMES  # noqa: E402
from vscreen.model.simulator import SimulationResult, SteadyState  # noqa: E402
from vscreen.pipeline.atomic import atomic_path  # noqa: E402

__all__ = ["plot_frequency_response", "plot_simulation"]


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def plot_simulation(result: SimulationResult, summary: SteadyState, out: Path) -> list[Path]:
    """Displacements, exciter speed and torque, trajectory, damper forces; returns the files."""
    out.mkdir(parents=True, exist_ok=True)
    t = result.t
    paths = []
    fig, axs = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    axs[0].plot(t, 1e3 * (result.X[:, 0] - result.X[0, 0]), lw=0.5)
    axs[0].set_ylabel("x_s [mm]")
    axs[1].plot(t, 1e3 * (result.X[:, 1] - result.X[0, 1]), lw=0.5)
    axs[1].set_ylabel("z_s [mm]")
    axs[2].plot(t, np.degrees(result.X[:, 2] - result.X[0, 2]), lw=0.5)
    axs[2].set_ylabel("phi_s [deg]")
    axs[2].set_xlabel("time [s]")
    fig.suptitle(f"Riddle motion from rest (cf. Fig. 7-9), control {result.scenario.control}")
    paths.append(_save(fig, out / "displacements.png"))

    fig, ax1 = plt.subplots(figsize=(9, 4))
    ax1.plot(t, result.exciter_speed / (2 * math.pi), "C0")
    ax1.set_ylabel("exciter frequency [Hz]", color="C0")
    ax1.set_xlabel("time [s]")
    ax2 = ax1.twinx()
    ax2.plot(t, result.motor_torque[:, 1], "C1", lw=0.5)
    ax2.set_ylabel("net motor torque [N m]", color="C1")
    fig.suptitle("Exciter speed and motor torque (Eq. 1)")
    paths.append(_save(fig, out / "exciter.png"))

    sl = result.window(*summary.t_window)
    fig, axs = plt.subplots(1, 2, figsize=(9, 4.5))
    x = 1e3 * (result.X[sl, 0] - result.X[sl, 0].mean())
    z = 1e3 * (result.X[sl, 1] - result.X[sl, 1].mean())
    axs[0].plot(x, z, lw=0.6)
    axs[0].set_xlabel("x_s [mm]")
    axs[0].set_ylabel("z_s [mm]")
    axs[0].set_aspect("equal", "datalim")
    axs[0].set_title(f"displacement, J_TL = {summary.j_tl:.2f}")
    ax, az = result.point_acceleration(result.params.l_a, result.params.h_a)
    axs[1].plot(ax[sl], az[sl], lw=0.6)
    axs[1].set_xlabel("a_x at (l_a, h_a) [m/s^2]")
    axs[1].set_ylabel("a_z [m/s^2]")
    axs[1].set_aspect("equal", "datalim")
    axs[1].set_title("acceleration (Eq. 9)")
    fig.suptitle("Nominal trajectories (cf. Fig. 10-11, 19, 22-25)")
    fig.tight_layout()
    paths.append(_save(fig, out / "trajectory.png"))

    if result.scenario.control != "none":
        n = int(round(0.2 * result.params.fs))
        s2 = slice(max(sl.stop - n, 0), sl.stop)
        fig, axs = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
        for j, name in enumerate(DAMPER_NAMES):
            a = axs[j % 2, j // 2]
            f = result.damper_force[s2, j]
            a.plot(t[s2], f[:, 1], "k--", lw=1, label="desired F_alg")
            a.plot(t[s2], f[:, 0], "C0", lw=1.2, label="actual F_mr")
            a.plot(t[s2], f[:, 2], "C2", lw=0.6, label="0 A bound")
            a.plot(t[s2], f[:, 3], "C3", lw=0.6, label="1 A bound")
            a.set_title(name.replace("_", " "))
            a.set_ylabel("force [N]")
        axs[0, 0].legend(fontsize=7)
        axs[1, 0].set_xlabel("time [s]")
        axs[1, 1].set_xlabel("time [s]")
        fig.suptitle("Damper force tracking (cf. Fig. 27-28)")
        fig.tight_layout()
        paths.append(_save(fig, out / "damper_forces.png"))
    return paths


def plot_frequency_response(fr, out: Path) -> Path:
    """Normalised amplitude over exciter frequency (cf. Fig. 12)."""
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for k, name in enumerate(("x_s", "z_s", "phi_s")):
        ax.plot(fr.frequency_hz, fr.normalised[k], ".-", ms=3, label=name)
    ax.set_xlabel("exciter frequency [Hz]")
    ax.set_ylabel(f"A / A({fr.f_nominal:g} Hz) [-]")
    ax.set_yscale("log")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("Normalised steady-state amplitude (cf. Fig. 12)")
    return _save(fig, out / "frequency_response.png")
