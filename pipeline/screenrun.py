"""Accelerometer runs of the screen: volts -> accelerations -> displacements and phi_s.

Per sensor (Sec. 3.2, 3.3; docs/formats.md):

1. ``g = sign (V - V0) / S`` per axis, with the manifest's sensitivity S
   (nominal ratiometric or calibrated). The zero levels V0 come from the rest
   window: at rest the sensor reads gravity only, ``(sin mu, cos mu)`` g on its
   X/Y axes for the mount angle mu of the manifest; without a rest window, the
   manifest's zero_g_v or the nominal supply/2 (with a warning).
2. Rotation by -mu to the riddle's axes, gravity removed (the rest-window
   mean, which is 1 g along h by construction). The sensors turn with the
   riddle, so its pitch leaks -g sin(phi_s) into x (0.16 m/s^2 per degree, in
   the resonance passages); ingest leaves it, and the identification's replay
   measures the model the same way (``screen_fit.sensor_frame``).
3. Eq. (8): low-pass 50 Hz, double integration with a 4 Hz high-pass
   (time-domain signals) and an 18 Hz high-pass (trajectory signals),
   zero-phase.

Before step 3 the evaluation board's first-order anti-aliasing filter
(manifest ``aa_filter_hz``, 50 Hz) is undone in-band: uncorrected it delays a
19 Hz vibration by 21 deg and attenuates it by 7 %.

Then the averaged location (l_a, h_a) is the mean of the sensors (Eq. 9 is
linear in l, h), phi_s comes from Eq. (10) as printed and from a least-squares
rigid-body fit over all sensors and both axes, and the nominal phase is
summarised: frequency, amplitudes and trajectory ellipse from the 4 Hz
signals; J_TL from the 18 Hz ones (a zero-phase filter leaves the x-z phase
alone, but an 18 Hz high-pass takes ~40 % off a 19 Hz amplitude, so
amplitudes are not read from them).
"""

from __future__ import annotations

import dataclasses as dc
import math
from dataclasses import dataclass, field

import numpy as np

from vscreen.model.errors import quote_list
from vscreen.model.filters import (
    FilterSettings,
    double_integrate,
    lowpass,
    undo_first_order_lowpass,
)
from vscreen.model.kinematics import phi_eq10, rigid_fit_matrix
from vscreen.model.metrics import j_tl, trajectory_ellipse
from vscreen.model.records import JsonRecord
from vscreen.model.sensors import G0, SENSOR_MODELS
from vscreen.model.signals import amplitude, dominant_frequency, robust_std
from vscreen.pipeline.manifest import Accelerometer, Manifest, ManifestError, ScreenRun
from vscreen.pipeline.rawio import RawFormatError, check_clipping, read_raw, repair_bad_samples

__all__ = ["RunSummary", "ScreenRecord", "SensorSignals", "process_screen_run"]

TIME_DOMAIN = FilterSettings(highpass_hz=4.0)
TRAJECTORY = FilterSettings(highpass_hz=18.0)
"""Eq. (8)'s trajectory setting, for the paper's screen at 19.2 Hz."""
TRAJECTORY_AT_HZ = 19.2
"""The paper's nominal frequency, which its 18 Hz trajectory high-pass sits just below [Hz]."""


def trajectory_filter(f_nominal: float) -> FilterSettings:
    """Eq. (8)'s trajectory setting for a screen running at ``f_nominal`` [Hz]: the
    paper's 18 Hz at 19.2 Hz or faster; for a slower screen the same fraction of its own
    frequency (0.94), so that the fundamental passes as in the paper. At 18 Hz a 15 Hz
    screen's fundamental would come out at 2 % (two zero-phase 4th-order passes), its
    second harmonic and the noise at full strength."""
    scale = min(1.0, f_nominal / TRAJECTORY_AT_HZ) if f_nominal > 0 else 1.0
    return dc.replace(TRAJECTORY, highpass_hz=round(TRAJECTORY.highpass_hz * scale, 2))


@dataclass(frozen=True)
class SensorSignals:
    """One sensor's conditioned signals (horizontal, vertical), SI units."""

    sensor: Accelerometer
    zero_v: tuple[float, float]
    acc: tuple[np.ndarray, np.ndarray] | None
    disp: tuple[np.ndarray, np.ndarray] | None
    """4 Hz high-pass displacements [m]; None once handed to a sink."""
    spikes: np.ndarray
    """Start times of impulsive events [s after the run's first sample]."""


@dataclass(frozen=True)
class RunSummary(JsonRecord):
    """Nominal-phase steady state of a run (in ``vscreen ingest --json`` and the store's
    ``screen_runs/<run>`` attribute ``summary_json``)."""

    name: str
    window_s: tuple[float, float]
    nominal_frequency_hz: float
    amplitude_x_mm: float
    amplitude_z_mm: float
    amplitude_phi_deg: float
    amplitude_phi_eq10_deg: float
    ellipse_mm: tuple[float, float]
    ellipse_angle_deg: float
    acceleration_amplitude_ms2: float
    j_tl: float
    warnings: tuple[str, ...]
    mounting_deviation_deg: dict[str, float] = field(default_factory=dict)
    """Per sensor: rotation [deg] that best aligns its vibration with the rigid-body
    motion the other sensors measure (:func:`mounting_check`); ~0 when the
    manifest's mount angle is right."""
    sensor_gain: dict[str, float] = field(default_factory=dict)
    """Per sensor (three or more): its vibration as a multiple of the rigid-body motion
    the other sensors measure (:func:`gain_check`); ~1 when its sensitivity is right
    (the twins' sensors, whose parts differ by up to 6 %: 0.94-1.08)."""


@dataclass(frozen=True)
class ScreenRecord:
    """A processed screen run."""

    run: ScreenRun
    time: np.ndarray
    fs: float
    sensors: tuple[SensorSignals, ...]
    acc_a: tuple[np.ndarray, np.ndarray]
    disp_a: tuple[np.ndarray, np.ndarray]
    traj_a: tuple[np.ndarray, np.ndarray]
    """Eq. (8)'s trajectory signals at (l_a, h_a) [m], high-passed at ``trajectory``."""
    trajectory: FilterSettings
    phi_eq10: np.ndarray
    phi_rigid: np.ndarray
    summary: RunSummary
    warnings: tuple[str, ...] = field(default=())


def _spike_times(ax: np.ndarray, az: np.ndarray, fs: float) -> np.ndarray:
    """Start times [s from the first sample] of impulsive events: bursts far outside
    the 50 Hz band (robust 8 sigma on either axis), one per cluster closer than 20 ms."""
    hit = np.zeros(ax.size, bool)
    for a in (ax, az):
        resid = a - lowpass(a, fs, 50.0)
        mad = robust_std(resid)
        if mad > 0:
            hit |= np.abs(resid) > 8 * mad
    hits = np.flatnonzero(hit)
    if hits.size == 0:
        return np.zeros(0)
    first = np.concatenate([[True], np.diff(hits) > 0.02 * fs])
    return hits[first] / fs


def _nominal_window(ax: np.ndarray, fs: float, run: ScreenRun) -> tuple[int, int, str]:
    """Samples of the steady nominal phase: from the manifest's motor times or detected."""
    n = ax.size
    if run.motor_on_s is not None and run.motor_off_s is not None:
        a = int((run.motor_on_s + 3.0) * fs)
        b = int((run.motor_off_s - 0.5) * fs)
        if b - a > 2 * fs:
            return a, min(b, n), "manifest motor times"
    # Dominant frequency in 0.5-s windows; nominal: within 1 % of the top plateau.
    w = int(0.5 * fs)
    k = n // w
    freqs = np.array([dominant_frequency(ax[i * w : (i + 1) * w], fs) for i in range(k)])
    rms = np.array([np.std(ax[i * w : (i + 1) * w]) for i in range(k)])
    live = rms > 0.2 * np.max(rms)
    if not live.any():
        raise RawFormatError(f"{run.file}: screen_run {run.name!r}: no vibration found")
    top = np.median(np.sort(freqs[live])[-max(3, live.sum() // 4) :])
    good = live & (np.abs(freqs - top) < 0.01 * top)
    best, cur, best_span = 0, 0, (0, 0)
    for i, g in enumerate(good):
        cur = cur + 1 if g else 0
        if cur > best:
            best, best_span = cur, (i - cur + 1, i + 1)
    a, b = (best_span[0] + 2) * w, (best_span[1] - 1) * w  # drop a second at the start
    if b - a < 2 * fs:
        raise RawFormatError(
            f"{run.file}: screen_run {run.name!r}: no steady nominal phase of at least 2 s "
            "found; give motor_on_s and motor_off_s"
        )
    return a, b, "detected from the frequency plateau"


def _check_sampling(raw, run: ScreenRun, manifest: Manifest, fs: float) -> None:
    """The file's sample rate must match the manifest's logger (the reader checks the
    file's header against its own sample interval)."""
    lg = manifest.logger
    if abs(fs - lg.sample_rate_hz) > 1e-3 * fs:
        raise ManifestError(
            f"{run.file}: screen_run {run.name!r}: the file samples at {fs:g} Hz,"
            f" the manifest's logger says {lg.sample_rate_hz:g} Hz"
        )


def _check_times(raw, run: ScreenRun, manifest: Manifest, fs: float) -> None:
    """The manifest's times of a run must lie inside its file (to a sample)."""
    end = float(raw.time[-1])
    where = f"{manifest.path}: screen_run[{manifest.screen_runs.index(run)}]"
    rest_end = run.rest_s[1] if run.rest_s else None
    for key, value in (
        ("rest_s", rest_end),
        ("motor_on_s", run.motor_on_s),
        ("motor_off_s", run.motor_off_s),
    ):
        if value is not None and value > end + 1.5 / fs:
            raise ManifestError(
                f"{where}.{key}: {value:g} s is past the end of {run.file.name} ({end:.3f} s)"
            )


def _rest_window(raw, run: ScreenRun, fs: float) -> slice | None:
    if run.rest_s is None:
        return None
    rest = slice(*np.searchsorted(raw.time, run.rest_s))
    if rest.stop - rest.start < 0.1 * fs:
        raise ManifestError(
            f"{run.file}: screen_run {run.name!r}: rest_s covers fewer than 0.1 s of samples"
        )
    return rest


def _sensor_volts(raw, run, manifest, s: Accelerometer, used: set, warnings, take: bool):
    """A sensor's X and Y channels [V]: present, assigned once, NaN repaired, in range."""
    chans = []
    lo, hi = manifest.logger.adc_range_v
    for axis, name in (("x", s.channel_x), ("y", s.channel_y)):
        if name in used:
            raise ManifestError(f"{manifest.path}: channel {name!r} is assigned twice")
        if name not in raw.columns:
            raise ManifestError(
                f"{run.file}: accelerometer {s.id!r}: channel {name!r} "
                f"(axis {axis}) not in the file (it has "
                f"{quote_list(raw.columns)})"
            )
        used.add(name)
        col = raw.columns.pop(name) if take else raw.columns[name]
        v = repair_bad_samples(col, name, raw, warnings)
        check_clipping(v, name, raw)
        if v.min() < lo - 0.01 or v.max() > hi + 0.01:
            raise RawFormatError(
                f"{run.file}: channel {name!r} has values outside the "
                f"logger's range {lo:g}-{hi:g} V: wrong units?"
            )
        chans.append(v)
    return chans


REST_MOTION_G = 0.05
"""Robust standard deviation [g] of a sensor channel within the rest window above which
the screen is taken to be moving there: about ten times an ADXL325/326's noise after its 50 Hz
filter (the twin's: 2-4 mg); the running screen shakes at 1-2 g RMS."""


def _rest_motion(chans, s: Accelerometer, rest: slice | None) -> float:
    """Largest robust standard deviation [g] of the sensor's two channels within the rest
    window (the median absolute deviation, scaled: an impact on the deck does not count)."""
    if rest is None:
        return 0.0
    return max(robust_std(c[rest]) for c in chans) / s.sensitivity_v_per_g


def _zero_levels(chans, s: Accelerometer, rest: slice | None, run, warnings):
    """Zero-g levels [V] of X and Y: from the rest window (gravity at the mount angle
    removed), else the manifest's zero_g_v, else the nominal supply/2 (warned)."""
    mu = math.radians(s.mount_angle_deg)
    sens = s.sensitivity_v_per_g
    if rest is not None:
        vx0 = float(np.mean(chans[0][rest])) - s.sign_x * sens * math.sin(mu)
        vy0 = float(np.mean(chans[1][rest])) - s.sign_y * sens * math.cos(mu)
        if max(abs(vx0 - s.supply_v / 2), abs(vy0 - s.supply_v / 2)) > 0.25:
            warnings.append(
                f"{run.name}: sensor {s.id}: zero-g levels {vx0:.3f}/{vy0:.3f} V "
                "from the rest window are far from supply/2: check the mount "
                "angle and the axis signs"
            )
        return vx0, vy0
    if s.zero_g_v is not None:
        return s.zero_g_v
    warnings.append(
        f"{run.name}: sensor {s.id}: no rest window and no zero_g_v; using "
        "the nominal supply/2, offsets will leak into the accelerations"
    )
    return s.supply_v / 2, s.supply_v / 2


def _accelerations(chans, s: Accelerometer, zero, rest: slice | None, run, warnings):
    """Volts -> horizontal/vertical acceleration without gravity [m/s^2] (steps 1-2)."""
    sens = s.sensitivity_v_per_g
    for v, v0, name in zip(chans, zero, (s.channel_x, s.channel_y), strict=True):
        g = np.abs(v - v0) / sens
        if np.max(g) > 0.98 * s.range_g:
            warnings.append(
                f"{run.name}: sensor {s.id} channel {name}: reaches "
                f"{np.max(g):.1f} g of its {s.range_g:g} g range"
            )
    gx = s.sign_x * (chans[0] - zero[0]) / sens * G0
    gy = s.sign_y * (chans[1] - zero[1]) / sens * G0
    mu = math.radians(s.mount_angle_deg)
    ax = gx * math.cos(mu) - gy * math.sin(mu)
    az = gx * math.sin(mu) + gy * math.cos(mu)
    del gx, gy
    if rest is not None:
        ax -= np.mean(ax[rest])
        az -= np.mean(az[rest])
    else:
        az -= G0
    return ax, az


EDGE_TAPER_S = 0.25
"""A log that begins (ends) with the screen moving has its accelerations tapered in
(out) over this long [s] (half a cosine) before Eq. (8)'s double integration. Its
zero-phase filters ring after an abrupt start for about 0.75 s (up to 3 mm at x_a on
the twin's run 1 begun 4 s in); tapered, x_a is within 0.05 mm of the truth from 0.25 s
on, as everywhere else. The accelerations themselves are stored untapered."""


def moving_edges(ax: np.ndarray, az: np.ndarray, fs: float) -> tuple[bool, bool]:
    """Whether the screen moves over the first and the last :data:`EDGE_TAPER_S` of a
    sensor's accelerations [m/s^2]: a robust spread above :data:`REST_MOTION_G`."""
    n = max(int(round(EDGE_TAPER_S * fs)), 1)
    lim = REST_MOTION_G * G0
    return tuple(
        max(robust_std(ax[sl]), robust_std(az[sl])) > lim for sl in (slice(n), slice(-n, None))
    )


def edge_taper(n_samples: int, fs: float, edges: tuple[bool, bool]) -> np.ndarray | None:
    """Weights that taper a signal in at its start and out at its end where ``edges``
    says it moves there (None where it moves at neither)."""
    if not any(edges):
        return None
    n = min(max(int(round(EDGE_TAPER_S * fs)), 1), n_samples // 2)
    ramp = 0.5 - 0.5 * np.cos(np.pi * np.arange(n) / n)
    w = np.ones(n_samples)
    if edges[0]:
        w[:n] = ramp
    if edges[1]:
        w[n_samples - n :] = ramp[::-1]
    return w


def _condition(ax, az, s: Accelerometer, fs: float, run, warnings, taper):
    """Spikes counted, the board's RC filter undone in-band, Eq. (8) at 4 Hz (step 3),
    the accelerations tapered by ``taper`` (None: as they are) for the integration."""
    spikes = _spike_times(ax, az, fs)
    if spikes.size:
        warnings.append(
            f"{run.name}: sensor {s.id}: {spikes.size} impulsive events above the "
            "50 Hz band (material impacts?); attenuated by the 50 Hz low-pass"
        )
    if s.aa_filter_hz is not None:
        ax = undo_first_order_lowpass(lowpass(ax, fs, 50.0), fs, s.aa_filter_hz)
        az = undo_first_order_lowpass(lowpass(az, fs, 50.0), fs, s.aa_filter_hz)
    w = 1.0 if taper is None else taper
    dx = double_integrate(ax * w, fs, TIME_DOMAIN)[2]
    dz = double_integrate(az * w, fs, TIME_DOMAIN)[2]
    return ax, az, dx, dz, spikes


MOUNT_TOLERANCE_DEG = 5.0
"""Largest disagreement [deg] between a sensor's declared mounting and what it measures."""
GAIN_WARNING = 1.25
"""A sensor reading the other sensors' rigid motion this many times over or under is
warned of [-] (the twins' sensors: 0.94-1.08)."""
GAIN_ERROR = 1.5
"""... and refused as a sensitivity error beyond this [-] (an ADXL325 declared as an
ADXL326 reads 3.05 times over; a 3.3 V supply declared as 3 V, 1.1 times, is under
both)."""
_DECIMATE = 4  # the check uses the 50 Hz low-passed accelerations at fs / 4


def _procrustes(q: np.ndarray, p: np.ndarray) -> tuple[float, float, float]:
    """Best orthogonal R with ``q @ R ~ p`` (rows: samples of (a_x, a_z)).

    Returns (angle [deg] = mu_true - mu_declared for a rotation, det R (-1: a
    mirror image), residual |q R - p| / |p|).
    """
    u, _, vt = np.linalg.svd(q.T @ p)
    r = u @ vt
    resid = float(np.linalg.norm(q @ r - p) / max(np.linalg.norm(p), 1e-300))
    return math.degrees(math.atan2(r[0, 1], r[0, 0])), float(np.linalg.det(r)), resid


def _rigid_prediction(acc: list[np.ndarray], positions, i: int) -> tuple[np.ndarray, float]:
    """Sensor ``i``'s acceleration as the rigid-body motion ``a_o + alpha x r`` that
    the other sensors (two or more) measure, and those sensors' own residual about
    that motion (|fit - measured| / |measured|)."""
    pos = np.asarray(positions, float)
    others = [j for j in range(len(acc)) if j != i]
    M = np.concatenate([np.stack([acc[j][:, k] for j in others]) for k in (0, 1)])
    c = rigid_fit_matrix(pos[others]) @ M

    def at(l_h):
        return np.stack([c[0] + l_h[1] * c[2], c[1] - l_h[0] * c[2]], axis=1)

    miss = sum(float(np.sum((at(pos[j]) - acc[j]) ** 2)) for j in others)
    fit = math.sqrt(miss) / max(float(np.linalg.norm(M)), 1e-300)
    return at(pos[i]), fit


def gain_check(acc: list[np.ndarray], positions) -> list[tuple[float, float, float]]:
    """Each sensor's vibration as a multiple of the rigid-body motion of the others.

    A wrong sensitivity (an ADXL326's 57 mV/g declared for an ADXL325's 174) scales
    one sensor's motion and leaves its direction: the others then agree with one
    rigid riddle among themselves, and its own reading is that motion times a gain.

    Parameters
    ----------
    acc : per sensor (three or more), (n, 2) accelerations (a_x, a_z) [m/s^2], mean
        removed, turned by the declared mount angles
    positions : per sensor (l, h) [m]

    Returns
    -------
    Per sensor: (gain [-], its residual about gain x prediction, the other sensors'
    residual about their own rigid fit), residuals relative to the motion.
    """
    out = []
    for i in range(len(acc)):
        p, others = _rigid_prediction(acc, positions, i)
        gain = float(np.sum(acc[i] * p) / max(float(np.sum(p * p)), 1e-300))
        resid = float(np.linalg.norm(acc[i] - gain * p) / max(np.linalg.norm(gain * p), 1e-300))
        out.append((gain, resid, others))
    return out


def mounting_check(acc: list[np.ndarray], positions) -> list[tuple[float, float, float, float]]:
    """Each sensor's vibration against the rigid-body motion of the others.

    The riddle is rigid at these frequencies, so every sensor's acceleration
    (already turned by its declared mount angle) is ``a_o + alpha x r`` of the
    others' rigid fit. A wrong mount angle turns one sensor's motion against it;
    swapped or reversed axes mirror it. Independent of zero-g offsets, unlike
    gravity at rest with nominal zero-g levels (their part-to-part spread is up
    to ~2 g on an ADXL326).

    Parameters
    ----------
    acc : per sensor, (n, 2) accelerations (a_x, a_z) [m/s^2], mean removed
    positions : per sensor (l, h) [m]

    Returns
    -------
    Per sensor: (angle [deg], det, residual after the best rotation, residual as
    declared). With two sensors the reference is the other sensor (no rotation term).
    """
    out = []
    for i in range(len(acc)):
        p = _rigid_prediction(acc, positions, i)[0] if len(acc) > 2 else acc[1 - i]
        ang, det, resid = _procrustes(acc[i], p)
        resid0 = float(np.linalg.norm(acc[i] - p) / max(np.linalg.norm(p), 1e-300))
        out.append((ang, det, resid, resid0))
    return out


def _check_mounting(acc, sensors, run, manifest, warnings) -> tuple[dict, dict]:
    """Refuse a sensor whose motion is turned or mirrored against the others', or
    scaled (:func:`_check_gains`); per sensor its deviation [deg] and gain [-]."""
    if len(sensors) < 2:
        warnings.append(f"{run.name}: one accelerometer: its mounting cannot be cross-checked")
        return {}, {}
    acc = [a - a.mean(axis=0) for a in acc]
    res = mounting_check(acc, [s.position_m for s in sensors])
    # The culprit is the sensor whose correction explains most of the disagreement.
    k = int(np.argmax([r0 - r for _, _, r, r0 in res]))
    ang, det, resid, resid0 = res[k]
    s = sensors[k]
    where = f"{manifest.path}: accelerometer[{manifest.accelerometers.index(s)}]"
    who = f"sensor {s.id!r}" if len(sensors) > 2 else f"sensors {sensors[0].id!r}/{sensors[1].id!r}"
    if det < 0 and resid < 0.5 * resid0:
        raise ManifestError(
            f"{where}: in run {run.name!r} {who} measures a mirror image of the riddle's "
            "motion: x and y channels swapped or one axis reversed (check channel_x, "
            "channel_y, sign_x, sign_y)"
        )
    if abs(ang) > MOUNT_TOLERANCE_DEG and resid < 0.5 * resid0:
        raise ManifestError(
            f"{where}.mount_angle_deg: in run {run.name!r} {who} is turned {ang:+.1f} deg "
            f"from the riddle's motion: the mount angle looks like "
            f"{s.mount_angle_deg + ang:.1f} deg, the manifest says {s.mount_angle_deg:g} deg"
        )
    gains = _check_gains(acc, sensors, run, manifest, warnings) if len(sensors) > 2 else {}
    worst = max(r for _, _, r, _ in res)
    if worst > 0.3:
        warnings.append(
            f"{run.name}: the sensors disagree with a rigid riddle by up to {100 * worst:.0f} % "
            "of the motion: check positions, channels and calibration"
        )
    return {s.id: round(r[0], 3) for s, r in zip(sensors, res, strict=True)}, gains


def _check_gains(acc, sensors, run, manifest, warnings) -> dict[str, float]:
    """Refuse a sensor that reads the others' rigid motion GAIN_ERROR times over (or
    under): a sensitivity not the sensor's; warn beyond GAIN_WARNING. Per sensor its
    gain. ``acc``: the sensors' accelerations, means removed."""
    res = gain_check(acc, [s.position_m for s in sensors])
    gains = {s.id: round(r[0], 4) for s, r in zip(sensors, res, strict=True)}
    # the culprit is the sensor without which the others agree best, and by far
    k = int(np.argmin([others for _, _, others in res]))
    gain, resid, others = res[k]
    rest = min(o for i, (_, _, o) in enumerate(res) if i != k)
    if not (others < 0.5 * rest and resid < 0.25 and max(gain, 1 / gain) > GAIN_WARNING):
        return gains
    s = sensors[k]
    where = f"{manifest.path}: accelerometer[{manifest.accelerometers.index(s)}]"
    nominal = SENSOR_MODELS[s.model].sensitivity_at(s.supply_v)
    given = not math.isclose(s.sensitivity_v_per_g, nominal, rel_tol=1e-9)
    source = "its sensitivity_v_per_g" if given else f"{s.model} at {s.supply_v:g} V"
    said = (
        f"in run {run.name!r} sensor {s.id!r} reads {gain:.3g} times the motion the other "
        f"sensors measure at its position (they agree within {100 * others:.1f} % without "
        f"it, it within {100 * resid:.1f} % after that gain): its sensitivity looks like "
        f"{1e3 * gain * s.sensitivity_v_per_g:.3g} mV/g, the manifest gives "
        f"{1e3 * s.sensitivity_v_per_g:.3g} mV/g ({source})"
    )
    for name, model in SENSOR_MODELS.items():
        typical = model.sensitivity_at(s.supply_v)
        if name != s.model and abs(typical / (gain * s.sensitivity_v_per_g) - 1) < 0.15:
            said += f"; an {name} gives {1e3 * typical:.3g} mV/g"
    if max(gain, 1 / gain) > GAIN_ERROR:
        raise ManifestError(f"{where}: {said}: check model, supply_v and sensitivity_v_per_g")
    warnings.append(f"{run.name}: {said}: check its calibration and mounting")
    return gains


def _check_rest_gravity(chans, s: Accelerometer, rest: slice | None, run, manifest) -> None:
    """With calibrated zero-g levels, gravity at rest must point as the mount angle says."""
    if rest is None or s.zero_g_v is None:
        return
    gx = s.sign_x * (float(np.mean(chans[0][rest])) - s.zero_g_v[0]) / s.sensitivity_v_per_g
    gy = s.sign_y * (float(np.mean(chans[1][rest])) - s.zero_g_v[1]) / s.sensitivity_v_per_g
    found = math.degrees(math.atan2(gx, gy))
    off = (found - s.mount_angle_deg + 180.0) % 360.0 - 180.0
    where = f"{manifest.path}: accelerometer[{manifest.accelerometers.index(s)}]"
    if abs(math.hypot(gx, gy) - 1.0) > 0.1:
        raise ManifestError(
            f"{where}: in run {run.name!r} sensor {s.id!r} reads {math.hypot(gx, gy):.2f} g "
            "at rest with its zero_g_v and sensitivity, not 1 g: check both"
        )
    if abs(off) > MOUNT_TOLERANCE_DEG:
        raise ManifestError(
            f"{where}.mount_angle_deg: in run {run.name!r} gravity at rest puts sensor "
            f"{s.id!r} at {found:.1f} deg, the manifest says {s.mount_angle_deg:g} deg"
        )


class _Sums:
    """Running sums over the sensors, instead of every sensor's arrays: Eq. (9) is
    linear, so the mean of the sensors is the averaged location, and the rigid fit is
    a fixed linear combination of all sensors' displacements."""

    def __init__(self, positions):
        self.pos = np.asarray(positions, float)
        self.check: list[np.ndarray] = []  # decimated accelerations for the mounting check
        self.W = rigid_fit_matrix(self.pos)
        self.front, self.rear = int(np.argmax(self.pos[:, 0])), int(np.argmin(self.pos[:, 0]))
        self.acc = self.disp = self.phi = None
        self.x_ends: dict[int, np.ndarray] = {}
        self.count = 0

    def add(self, ax, az, dx, dz) -> None:
        j, n_s = self.count, len(self.pos)
        self.check.append(np.stack([ax[::_DECIMATE], az[::_DECIMATE]], axis=1))
        if j == 0:
            self.acc, self.disp = [ax.copy(), az.copy()], [dx.copy(), dz.copy()]
            self.phi = self.W[2, j] * dx + self.W[2, n_s + j] * dz
        else:
            for acc, new in ((self.acc[0], ax), (self.acc[1], az)):
                acc += new
            for disp, new in ((self.disp[0], dx), (self.disp[1], dz)):
                disp += new
            self.phi += self.W[2, j] * dx + self.W[2, n_s + j] * dz
        if j in (self.front, self.rear):
            self.x_ends[j] = dx
        self.count += 1

    def means(self):
        for arr in self.acc + self.disp:
            arr /= self.count
        return self.acc, self.disp


def _summary(
    run, raw, fs, window, lp_a, disp_a, traj_a, phi_fit, phi10, warnings, mounting, gains
) -> RunSummary:
    a, b, how = window
    sl = slice(a, b)
    f0 = dominant_frequency(traj_a[0][sl], fs)
    period = max(int(round(fs / f0)), 4)
    major, minor, ang = trajectory_ellipse(disp_a[0][sl], disp_a[1][sl])
    return RunSummary(
        name=run.name,
        window_s=(float(raw.time[a]), float(raw.time[b - 1])),
        nominal_frequency_hz=f0,
        amplitude_x_mm=1e3 * amplitude(disp_a[0][sl], period),
        amplitude_z_mm=1e3 * amplitude(disp_a[1][sl], period),
        amplitude_phi_deg=math.degrees(amplitude(phi_fit[sl], period)),
        amplitude_phi_eq10_deg=math.degrees(amplitude(phi10[sl], period)),
        ellipse_mm=(1e3 * major, 1e3 * minor),
        ellipse_angle_deg=math.degrees(ang),
        acceleration_amplitude_ms2=trajectory_ellipse(lp_a[0][sl], lp_a[1][sl])[0],
        j_tl=j_tl(traj_a[0][sl], traj_a[1][sl], fs, f0),
        warnings=tuple(warnings + [f"{run.name}: nominal window {how}"]),
        mounting_deviation_deg=mounting,
        sensor_gain=gains,
    )


def process_screen_run(run: ScreenRun, manifest: Manifest, sink=None) -> ScreenRecord:
    """Read, check, calibrate and condition one screen run.

    Parameters
    ----------
    sink : optional callable ``sink(kind, *arrays)`` that receives the raw table
        (``"raw", table``) and each sensor's signals as soon as they exist
        (``"sensor", signals``), e.g. to write them to a store; the record then
        keeps neither, so memory stays bounded by a few channels for long logs.
    """
    raw = read_raw(run.file, run.format)
    if sink is not None:
        sink("raw", raw)
    warnings = list(raw.warnings)
    fs = 1.0 / float(np.median(np.diff(raw.time)))
    _check_sampling(raw, run, manifest, fs)
    _check_times(raw, run, manifest, fs)
    rest = _rest_window(raw, run, fs)
    sums = _Sums([s.position_m for s in manifest.accelerometers])
    used: set[str] = set()
    sensors: list[SensorSignals] = []
    moving: dict[str, float] = {}
    edges = taper = None
    for s in manifest.accelerometers:
        chans = _sensor_volts(raw, run, manifest, s, used, warnings, take=sink is not None)
        if (g_rms := _rest_motion(chans, s, rest)) > REST_MOTION_G:
            moving[s.id] = g_rms
        _check_rest_gravity(chans, s, rest, run, manifest)
        zero = _zero_levels(chans, s, rest, run, warnings)
        ax, az = _accelerations(chans, s, zero, rest, run, warnings)
        del chans
        if edges is None:  # one riddle: its first sensor tells whether it moves there
            edges = moving_edges(ax, az, fs)
            taper = edge_taper(ax.size, fs, edges)
        ax, az, dx, dz, spikes = _condition(ax, az, s, fs, run, warnings, taper)
        sums.add(ax, az, dx, dz)
        signals = SensorSignals(sensor=s, zero_v=zero, acc=(ax, az), disp=(dx, dz), spikes=spikes)
        if sink is not None:
            sink("sensor", signals)
            signals = dc.replace(signals, acc=None, disp=None)
        sensors.append(signals)
        del ax, az, dx, dz, signals
    if moving:
        # usable (the offsets it leaves are high-passed away), but not what the
        # manifest says: a log begun with the screen running and rest_s copied from one
        # begun at rest
        shakes = ", ".join(f"{k} {v:.2f} g" for k, v in moving.items())
        warnings.append(
            f"{run.name}: rest_s {list(run.rest_s)} s: the screen is moving there "
            f"({shakes}, robust standard deviation; at rest a few mg): the zero levels are "
            "a moving screen's means; give a window at rest, before the start-up or after "
            "the run-down"
        )
    if taper is not None:
        where = " and ".join(v for v, e in zip(("begins", "ends"), edges, strict=True) if e)
        warnings.append(
            f"{run.name}: the log {where} with the screen moving: its accelerations are "
            f"tapered over {EDGE_TAPER_S:g} s there before the double integration (Eq. 8), "
            "whose filters would ring for about 0.75 s; the displacements there are not "
            "measured"
        )
    mounting, gains = _check_mounting(sums.check, manifest.accelerometers, run, manifest, warnings)
    acc_sum, disp_sum = sums.means()
    lp_a = tuple(lowpass(acc_sum[k], fs, 50.0) for k in range(2))
    disp_a = tuple(disp_sum)
    window = _nominal_window(lp_a[0], fs, run)
    # the trajectory high-pass below the run's own frequency (the 4 Hz signal's)
    traj = trajectory_filter(dominant_frequency(disp_a[0][window[0] : window[1]], fs))
    w = 1.0 if taper is None else taper
    traj_a = tuple(double_integrate(acc_sum[k] * w, fs, traj)[2] for k in range(2))
    del acc_sum
    pos, front, rear = sums.pos, sums.front, sums.rear
    phi10 = phi_eq10(sums.x_ends[rear], sums.x_ends[front], *pos[rear], *pos[front])
    summary = _summary(
        run, raw, fs, window, lp_a, disp_a, traj_a, sums.phi, phi10, warnings, mounting, gains
    )
    return ScreenRecord(
        run=run,
        time=raw.time,
        fs=fs,
        sensors=tuple(sensors),
        acc_a=lp_a,
        disp_a=disp_a,
        traj_a=traj_a,
        trajectory=traj,
        phi_eq10=phi10,
        phi_rigid=sums.phi,
        summary=summary,
        warnings=tuple(warnings),
    )
