"""The report's figures, drawn from what a campaign store holds (PNG, base64).

Each function takes the open store and returns a :class:`Figure` (image and
caption naming the paper's figure and the processing), or None when the store
lacks the data. Nothing here simulates or fits: it only draws stored results.
"""

from __future__ import annotations

import base64
import io
import json
import math
from dataclasses import dataclass
from fractions import Fraction

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import FuncFormatter, NullFormatter  # noqa: E402

from vscreen.model.screen import DAMPER_NAMES  # noqa: E402
from vscreen.pipeline.h5store import (  # noqa: E402
    damper_segments,
    h5_key,
    h5_name,
    level_of,
    read_record,
)
from vscreen.pipeline.identify import lags_in_words  # noqa: E402
from vscreen.pipeline.predict import HISTORY  # noqa: E402
from vscreen.pipeline.screenrun import RunSummary  # noqa: E402
from vscreen.pipeline.validate import SEMI_DALPHA, ValidationResult  # noqa: E402

__all__ = ["Figure", "all_figures"]

PI = math.pi


@dataclass(frozen=True)
class Figure:
    """One embedded figure."""

    key: str
    title: str
    caption: str
    png_base64: str


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, dpi=90, format="png", bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _pi_label(d: float) -> str:
    q = round(d / (PI / 4))
    if abs(q * PI / 4 - d) > 1e-9:
        return f"{d / PI:+.3f}π"
    if q == 0:
        return "0"
    sign, r = ("−" if q < 0 else ""), Fraction(abs(q), 4)
    return f"{sign}π" if r == 1 else f"{sign}{r} π"


def motor_curve(h5):
    g = h5.get("validation/motor_curve")
    if g is None:
        return None
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(g["speed"][...], g["torque"][...])
    ax.set(xlabel="motor speed [Hz]", ylabel="torque [N m]")
    ax.grid(alpha=0.3)
    return Figure(
        "fig4",
        "Motor torque curve",
        "Paper Fig. 4: Kloss curve, Eq. (1), of the model used.",
        _png(fig),
    )


def spectrogram(h5):
    g = h5.get("validation/spectrogram")
    if g is None:
        return None
    fig, ax = plt.subplots(figsize=(7, 3.5))
    psd = np.maximum(g["psd"][...], 1e-12)
    m = ax.pcolormesh(g["time"][...], g["frequency"][...], 10 * np.log10(psd), shading="auto")
    fig.colorbar(m, ax=ax, label="PSD [dB re 1 (m/s²)²/Hz]")
    ax.set(xlabel="time [s]", ylabel="frequency [Hz]")
    return Figure(
        "fig6",
        "Spectrogram of the measured horizontal acceleration",
        f"Paper Fig. 6: run {h5_name(g.attrs['run'])}, averaged horizontal acceleration (sensors "
        "rotated to the horizontal, gravity removed, 50 Hz low-pass), 1-s Hann segments, "
        "75 % overlap.",
        _png(fig),
    )


_FIG7_9 = (
    "Measured: Eq. (8), zero-phase, 50 Hz low-pass and 4 Hz high-pass; phi_s by the "
    "rigid-body fit over all sensors. Simulated: the identified model with the identified "
    "switch times, displacement about its mean (no filter). At 19 Hz the two drift apart "
    "in phase; their envelopes are what the fit matched."
)


def _identified_run(h5):
    """(name, simulated group, measured group) of the first identified screen run, or None."""
    ident = h5.get("identification/screen/runs")
    if ident is None or not len(ident):
        return None
    name = next(iter(ident))
    return name, ident[name], h5[f"screen_runs/{name}"]


def screen_time_series(h5):
    run = _identified_run(h5)
    if run is None:
        return None
    name, sim, meas = run
    t = meas["raw/time"][...]
    series = (
        ("x_a [mm]", meas["averaged/x_a"][...] * 1e3, sim["x_a"][...] * 1e3),
        ("z_a [mm]", meas["averaged/z_a"][...] * 1e3, sim["z_a"][...] * 1e3),
        ("φ_s [mrad]", meas["phi_s/rigid_fit"][...] * 1e3, sim["phi_s"][...] * 1e3),
    )
    fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True, layout="constrained")
    for ax, (label, m, s) in zip(axs, series, strict=True):
        ax.plot(t, m, lw=0.3, label="measured")
        ax.plot(sim["time"][...], s, lw=0.3, alpha=0.7, label="identified model")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axs[0].legend(loc="upper right")
    axs[-1].set_xlabel("time [s]")
    return Figure(
        "fig7_9",
        "Measured and simulated displacements and pitch",
        f"Paper Fig. 7-9: run {h5_name(name)}. " + _FIG7_9,
        _png(fig),
    )


def screen_trajectories(h5):
    run = _identified_run(h5)
    if run is None:
        return None
    name, sim, meas = run
    summary = RunSummary.from_json(json.loads(meas.attrs["summary_json"]))
    t0, t1 = summary.window_s
    fs = float(meas.attrs["sample_rate_hz"])
    n = int(round(2 * fs / summary.nominal_frequency_hz))
    t = meas["raw/time"][...]
    i = int(np.searchsorted(t, 0.5 * (t0 + t1)))
    ts = sim["time"][...]
    j = int(np.searchsorted(ts, 0.5 * (t0 + t1)))
    xs, zs = sim["x_a"][j : j + n], sim["z_a"][j : j + n]
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    xm, zm = meas["averaged/x_a"][i : i + n], meas["averaged/z_a"][i : i + n]
    ax.plot((xm - xm.mean()) * 1e3, (zm - zm.mean()) * 1e3, label="measured")
    ax.plot((xs - xs.mean()) * 1e3, (zs - zs.mean()) * 1e3, "--", label="identified model")
    ax.set(xlabel="x_a [mm]", ylabel="z_a [mm]", aspect="equal")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return Figure(
        "fig10_11",
        "Nominal trajectory at the averaged sensor location",
        f"Paper Fig. 10-11: run {h5_name(name)}, two periods in the middle of the nominal window. "
        "Measured: Eq. (8), zero-phase, 4 Hz high-pass (the 18 Hz trajectory setting "
        "attenuates the 19 Hz motion itself). Simulated: identified model, about its mean.",
        _png(fig),
    )


def log_y(ax) -> None:
    """A logarithmic y axis labelled in plain numbers (0.01, 0.1, 1, 10): matplotlib's own
    labels are math text, which the report's literal text (:func:`all_figures`) would
    print as ``$\\mathdefault{10^{1}}$``."""
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())


def frequency_response(h5):
    g = h5.get("validation/frequency_response")
    if g is None:
        return None
    fig, axs = plt.subplots(1, 3, figsize=(11, 3.3), sharey=True, layout="constrained")
    for control, cg in g.items():
        f, a = cg["frequency"][...], cg["normalised"][...]
        for k, ax in enumerate(axs):
            ax.plot(f, a[k], label={"none": "no dampers"}.get(control, f"dampers {control}"))
    for ax, lab in zip(axs, ("x_s", "z_s", "φ_s"), strict=True):
        ax.set(xlabel="exciter frequency [Hz]", title=lab)
        log_y(ax)
        ax.grid(alpha=0.3)
    axs[0].set_ylabel("A / A_n")
    axs[0].legend(fontsize=8)
    res = json.loads(g["none"].attrs["resonance_json"]) if "none" in g else {}
    peaks = ", ".join(f"{k} {v:.2f} Hz" for k, v in res.items())
    f_n = float(g["none"].attrs["f_nominal_hz"]) if "none" in g else float("nan")
    record = read_record(h5, "validation", ValidationResult)
    modes = record.modes if record is not None else {}
    for k, dof in enumerate(("x", "z", "phi")):
        if dof in modes:
            axs[k].axvline(modes[dof].unbalance_peak_hz, color="k", lw=0.6, ls=":")
    linear = "; ".join(
        f"{m.dof} f_n {m.natural_frequency_hz:.2f} Hz, ζ {m.damping_ratio:.3f}, "
        f"unbalance peak {m.unbalance_peak_hz:.2f} Hz"
        for m in modes.values()
    )
    return Figure(
        "fig12",
        "Frequency response",
        "Paper Fig. 12: RMS over five steady cycles with the exciter held at each speed, "
        f"normalised by the amplitude at {f_n:.2f} Hz, the validated model's nominal speed "
        f"without dampers (the paper's: 19.2 Hz). Peaks without dampers: {peaks}."
        + (
            f" Linear modes (python-control: the suspension linearised about its static "
            f"equilibrium, exciter locked, no Coulomb friction; dotted lines): {linear}."
            if linear
            else ""
        ),
        _png(fig),
    )


def _segments(h5):
    """(case, segment) of every damper segment, in the store's order (a file of several
    cases: each segment's own)."""
    for _, case, seg in damper_segments(h5):
        yield case, seg


def _cases(h5) -> list[tuple[str, dict[float, h5py.Group]]]:
    """Each excitation case's segments at one level, by level, over the tests that record
    it (one file per level tied by ``case``, or one file with its levels), in the store's
    order; level histories: :func:`_histories`."""
    out: dict[str, dict[float, h5py.Group]] = {}
    for case, seg in _segments(h5):
        if not seg.attrs.get("level_history", False):
            out.setdefault(case, {})[level_of(seg.attrs)] = seg
    return list(out.items())


def _histories(h5) -> list[tuple[str, h5py.Group]]:
    """(case, segment) of each record whose level switches during it."""
    return [(c, s) for c, s in _segments(h5) if s.attrs.get("level_history", False)]


HISTORY_WINDOW_S = 1.0
"""Seconds of a level history drawn against time (from the middle of the record) [s]."""
HISTORY_CAPTION = (
    f"Left: {HISTORY_WINDOW_S:g} s from the middle of each record, force and the commanded "
    "level (grey); right: force against piston velocity over the record."
)
"""What :func:`_history_figure` draws, for its figures' captions."""


def _history_figure(histories, pick, unit: str, what: str):
    """Per record whose level switches: force against time over :data:`HISTORY_WINDOW_S`
    with the commanded level, and force against velocity, measured and ``what``."""
    fig, axs = plt.subplots(
        len(histories), 2, figsize=(10, 3 * len(histories)), squeeze=False, layout="constrained"
    )
    for row, (case, seg) in enumerate(histories):
        fm = pick(case)
        if fm is None:
            continue
        t, v, f = seg["time"][...], seg["velocity"][...], seg["force"][...]
        a, b = np.searchsorted(t, t[t.size // 2] + np.array([-0.5, 0.5]) * HISTORY_WINDOW_S)
        w = slice(int(a), int(b))
        ax = axs[row, 0]
        ax.plot(t[w], f[w], ".", ms=1.5, alpha=0.5, label="measured")
        ax.plot(t[w], fm[w], lw=0.8, label=what)
        ax.set(xlabel="time [s]", ylabel="force [N]", title=case)
        ax.grid(alpha=0.3)
        lv = ax.twinx()
        lv.plot(t[w], seg["level"][w], lw=0.6, color="0.5")
        lv.set_ylabel(f"commanded level [{unit}]", color="0.4")
        ax = axs[row, 1]
        ax.plot(1e3 * v, f, ".", ms=1, alpha=0.3, label="measured")
        ax.plot(1e3 * v, fm, ".", ms=1, alpha=0.3, label=what)
        ax.set(xlabel="velocity [mm/s]", ylabel="force [N]", title=f"{case}, whole record")
        ax.grid(alpha=0.3)
    if axs[0, 0].get_legend_handles_labels()[0]:
        axs[0, 0].legend(fontsize=7, markerscale=6, loc="upper left")
    return fig


def _loops(cases, pick, lo_hi, unit: str):
    """Force-velocity and force-displacement loops, measured and modelled, per case.

    ``pick(case, level)`` gives the model force of ``case`` at ``level`` (None: none).
    """
    fig, axs = plt.subplots(
        len(cases), 2, figsize=(10, 3 * len(cases)), squeeze=False, layout="constrained"
    )
    for row, (case, segs) in enumerate(cases):
        for level in lo_hi:
            seg = next((s for lv, s in segs.items() if abs(lv - level) < 1e-6), None)
            fm = pick(case, level)
            if seg is None or fm is None:
                continue
            x, v, f = seg["displacement"][...], seg["velocity"][...], seg["force"][...]
            for ax, u, lab in (
                (axs[row, 0], v, "velocity [mm/s]"),
                (axs[row, 1], x, "displacement [mm]"),
            ):
                ax.plot(1e3 * u, f, ".", ms=1, alpha=0.4, label=f"measured {level:g} {unit}")
                ax.plot(1e3 * u, fm, lw=0.8, label=f"model {level:g} {unit}")
                ax.set(xlabel=lab, ylabel="force [N]", title=case)
                ax.grid(alpha=0.3)
    if axs[0, 0].get_legend_handles_labels()[0]:
        axs[0, 0].legend(fontsize=7, markerscale=8)
    return fig


def damper_history_overlays(h5):
    ident = h5.get("identification/damper")
    if ident is None or "damper_tests" not in h5 or not ident.attrs.get("level_history"):
        return None
    low = min((g for g in ident.values() if "level" in g.attrs), key=lambda g: g.attrs["level"])
    unit = str(ident.attrs.get("level_unit", "A"))

    def pick(case):
        key = f"{h5_key(case)}_model_force"
        return low[key][...] if key in low else None

    fig = _history_figure(_histories(h5), pick, unit, "model")
    return Figure(
        "damper_history",
        "MR damper: records whose level switches, measured and fitted force",
        f"{HISTORY_CAPTION} Model: {ident.attrs.get('model_class', '?')} fitted at the two "
        "levels at once, "
        "the field lagging the command by "
        f"{lags_in_words(ident.attrs['level_lag_s'], ident.attrs.get('level_lag_down_s'))}.",
        _png(fig),
    )


def damper_overlays(h5):
    ident = h5.get("identification/damper")
    if ident is None or "damper_tests" not in h5 or ident.attrs.get("level_history"):
        return None
    groups = {level_of(g.attrs): g for g in ident.values() if {"level", "current_a"} & set(g.attrs)}
    if not groups:
        return None
    levels = sorted(groups)
    unit = str(ident.attrs.get("level_unit", "A"))
    kind = str(ident.attrs.get("model_class", "eq11"))

    def pick(case, level):
        key = f"{h5_key(case)}_model_force"
        return groups[level][key][...] if key in groups[level] else None

    fig = _loops(_cases(h5), pick, sorted({levels[0], levels[-1]}), unit)
    return Figure(
        "fig14_16",
        "MR damper: measured and fitted force",
        "Paper Fig. 14-16: force-velocity and force-displacement loops of each excitation "
        f"case at the lowest and highest level; model: {kind} fitted jointly over the "
        "cases of each level. Velocity by Savitzky-Golay differentiation of the measured "
        "displacement.",
        _png(fig),
    )


def damper_history_prediction(h5):
    g = h5.get("prediction/damper")
    if g is None or "damper_tests" not in h5 or not (histories := _histories(h5)):
        return None
    unit = str(next(iter(h5["damper_tests"].values())).attrs.get("level_unit", "A"))

    def pick(case):
        key = f"{h5_key(case)}_{HISTORY}_predicted_force"
        return g[key][...] if key in g else None

    fig = _history_figure(histories, pick, unit, "predicted")
    return Figure(
        "damper_history_prediction",
        "MR damper: records whose level switches, not used for fitting, predicted",
        f"{HISTORY_CAPTION} Predicted along the commanded level by the "
        f"{g.attrs.get('model_class', '?')} "
        f"model identified in {g.attrs.get('model_store', '?')} (vscreen predict; no "
        "refitting).",
        _png(fig),
    )


def damper_prediction(h5):
    g = h5.get("prediction/damper")
    if g is None or "damper_tests" not in h5:
        return None
    cases = _cases(h5)
    if not cases:
        return None
    levels = sorted({lv for _, segs in cases for lv in segs})
    unit = str(next(iter(h5["damper_tests"].values())).attrs.get("level_unit", "A"))

    def pick(case, level):
        key = f"{h5_key(case)}_{level:g}{unit}_predicted_force"
        return g[key][...] if key in g else None

    fig = _loops(cases, pick, sorted({levels[0], levels[-1]}), unit)
    return Figure(
        "damper_prediction",
        "MR damper: records not used for fitting, predicted",
        f"Force of each record of this store at its lowest and highest level, measured and "
        f"predicted by the {g.attrs.get('model_class', '?')} model identified in "
        f"{g.attrs.get('model_store', '?')} (vscreen predict; no refitting).",
        _png(fig),
    )


def passive(h5):
    g = h5.get("validation/passive")
    if g is None:
        return None
    fig = plt.figure(figsize=(11, 6.5), layout="constrained")
    grid = fig.add_gridspec(3, 3)
    tax = fig.add_subplot(grid[:, 2])
    order = [c for c in ("none", "0A", "1A") if c in g]
    for k, name in enumerate(order):
        cg = g[name]
        ax = fig.add_subplot(grid[k, :2])
        t = cg["time"][...]
        ax.plot(t, cg["x_s"][...] * 1e3, lw=0.3, label="x_s")
        ax.plot(t, cg["z_s"][...] * 1e3, lw=0.3, alpha=0.7, label="z_s")
        ax.set(ylabel="[mm]", title={"none": "no dampers"}.get(name, f"dampers at {name}"))
        ax.grid(alpha=0.3)
        tr = cg["trajectory"][...] * 1e3
        tax.plot(tr[0], tr[1], label={"none": "no dampers"}.get(name, name))
    ax.set_xlabel("time [s]")
    tax.set(xlabel="x_s [mm]", ylabel="z_s [mm]", aspect="equal", title="nominal")
    tax.legend(fontsize=8)
    tax.grid(alpha=0.3)
    return Figure(
        "fig18_19",
        "Passive suspension: start-up, nominal and stop",
        "Paper Fig. 18-19: simulated x_s, z_s of the centre of mass from the static "
        "equilibrium, without dampers and with the four dampers at constant 0 A and 1 A; "
        "right: two nominal periods.",
        _png(fig),
    )


def dissipative_domain(h5):
    g = h5.get("validation/dissipative_domain")
    if g is None:
        return None
    v = g["velocity"][...]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(v, g["force_lb"][...], label="lower current model")
    ax.plot(v, g["force_ub"][...], label="upper current model")
    ax.fill_between(v, g["force_lb"][...], g["force_ub"][...], alpha=0.15)
    ax.set(xlabel="piston velocity [m/s]", ylabel="force [N]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return Figure(
        "fig21",
        "Dissipative domain",
        f"Paper Fig. 21: one steady cycle of a sinusoidal piston motion at "
        f"{g.attrs['frequency_hz']:.2f} Hz and {1e3 * g.attrs['amplitude_m']:.2f} mm, the "
        "validated model's nominal operation without dampers (the paper's: 18.85 Hz, 1.8 mm); "
        "the semi-active damper can produce any force between the two curves (Eq. 13).",
        _png(fig),
    )


def _trajectory_grid(groups, title_fn):
    n = len(groups)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    fig, axs = plt.subplots(
        rows, cols, figsize=(3 * cols, 3 * rows), squeeze=False, layout="constrained"
    )
    lim = max(np.abs(cg["trajectory"][...]).max() for cg in groups) * 1.1e3
    for ax, cg in zip(axs.flat, groups, strict=False):
        tr = cg["trajectory"][...] * 1e3
        ax.plot(tr[0], tr[1])
        ax.set(xlim=(-lim, lim), ylim=(-lim, lim), aspect="equal", title=title_fn(cg))
        ax.grid(alpha=0.3)
    for ax in axs.flat[n:]:
        ax.set_visible(False)
    for ax in axs[-1]:
        ax.set_xlabel("x_s [mm]")
    for ax in axs[:, 0]:
        ax.set_ylabel("z_s [mm]")
    return fig


def active(h5):
    g = h5.get("validation/active")
    if g is None:
        return None
    groups = sorted(g.values(), key=lambda c: c.attrs["dalpha_rad"])
    fig = _trajectory_grid(
        groups, lambda c: f"Δα = {_pi_label(c.attrs['dalpha_rad'])}, J_TL {c.attrs['j_tl']:.2f}"
    )
    return Figure(
        "fig22_23",
        "Active control: nominal trajectories",
        "Paper Fig. 22-23: the four dampers produce F_alg of Eq. (12) unclipped; two "
        "nominal periods of the centre of mass.",
        _png(fig),
    )


def _semi_table(h5):
    """The semi-active cases of Table 2 (Delta alpha = -pi ... 3/4 pi in pi/4 steps)."""
    g = h5["validation/semi"]
    return [min(g.values(), key=lambda c: abs(c.attrs["dalpha_rad"] - d)) for d in SEMI_DALPHA]


def semi_trajectories(h5):
    if "validation/semi" not in h5:
        return None
    fig = _trajectory_grid(
        _semi_table(h5),
        lambda c: f"Δα = {_pi_label(c.attrs['dalpha_rad'])}, J_TL {c.attrs['j_tl']:.2f}",
    )
    return Figure(
        "fig24_25",
        "Semi-active control: nominal trajectories",
        "Paper Fig. 24-25: F_alg of Eq. (12) clipped to the dissipative domain of the lower "
        "and upper current models (Eq. 13); two nominal periods.",
        _png(fig),
    )


def j_tl_curve(h5):
    g = h5.get("validation/semi")
    if g is None:
        return None
    pts = sorted((c.attrs["dalpha_rad"], c.attrs["j_tl"]) for c in g.values())
    d, j = np.array(pts).T
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(d / PI, j, "o-", ms=3)
    ax.set(xlabel="Δα [π rad]", ylabel="J_TL", ylim=(0, 1.05))
    ax.grid(alpha=0.3)
    return Figure(
        "fig26",
        "Trajectory linearity over the controller phase",
        "Paper Fig. 26: J_TL of Eq. (14) (lag of the cross-correlation maximum of steady x_s "
        f"and z_s, last 3 s of a 6-s nominal run) at {len(d)} values of Δα.",
        _png(fig),
    )


def force_tracking(h5):
    if "validation/semi" not in h5:
        return None
    cases = [
        c
        for d in (-0.75 * PI, 0.25 * PI)
        for c in _semi_table(h5)
        if abs(c.attrs["dalpha_rad"] - d) < 1e-6
    ]
    fs = read_record(h5, "validation", ValidationResult).model.fs
    fig, axs = plt.subplots(
        4, len(cases), figsize=(5 * len(cases), 9), squeeze=False, sharex=True, layout="constrained"
    )
    for col, cg in enumerate(cases):
        f = cg["forces"][...]
        t = np.arange(f.shape[2]) / fs
        for j, name in enumerate(DAMPER_NAMES):
            ax = axs[j, col]
            ax.fill_between(
                t,
                np.minimum(f[j, 2], f[j, 3]),
                np.maximum(f[j, 2], f[j, 3]),
                alpha=0.2,
                label="bounds (Eq. 13)",
            )
            ax.plot(t, f[j, 1], "--", lw=0.8, label="F_alg")
            ax.plot(t, f[j, 0], lw=0.8, label="F_mr")
            jft = cg["j_ft"][j] if "j_ft" in cg else float("nan")
            ax.set(
                title=f"Δα = {_pi_label(cg.attrs['dalpha_rad'])}: {name}, J_FT {jft:.2f}",
                ylabel="[N]",
            )
            ax.grid(alpha=0.3)
        axs[-1, col].set_xlabel("time [s]")
    axs[0, 0].legend(fontsize=7)
    return Figure(
        "fig27_28",
        "Semi-active force tracking",
        "Paper Fig. 27-28: desired force F_alg (Eq. 12), realised force F_mr and the bounds "
        "of the lower and upper current models, over the last 0.3 s of the nominal run.",
        _png(fig),
    )


FIGURES = (
    motor_curve,
    spectrogram,
    screen_time_series,
    screen_trajectories,
    frequency_response,
    damper_overlays,
    damper_history_overlays,
    damper_prediction,
    damper_history_prediction,
    passive,
    dissipative_domain,
    active,
    semi_trajectories,
    j_tl_curve,
    force_tracking,
)


def all_figures(h5) -> list[Figure]:
    """Every figure the store has data for, in the paper's order.

    Text is drawn literally: names from a user's files may hold ``$`` (which
    matplotlib would parse as math, and fail on ``a$\\x$b``).
    """
    with plt.rc_context({"text.parse_math": False}):
        return [f for f in (fn(h5) for fn in FIGURES) if f is not None]
