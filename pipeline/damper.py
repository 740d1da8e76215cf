"""Damper test records: channels to SI, segmentation by control level, piston velocity.

Each record of the manifest is read (:mod:`vscreen.pipeline.rawio`), its force
and displacement channels are scaled (``value = scale (raw - offset)``), split
into one segment per control level (current or voltage), and within each
segment the window of motion is found *by motion*: the moving standard
deviation of the displacement (about its moving mean, so a piston resting at
one end of its stroke counts as rest, not as a large displacement).

- ``excitation = "sine"``: the span where that deviation over one period stays
  above half its maximum, less one period at each end (the test machine's
  ramps); amplitudes are medians over whole periods of each period's half
  peak-to-peak range.
- ``"sweep"`` and ``"random"``: the whole moving window, from the first to the
  last sample where the moving RMS of the velocity over 0.2 s exceeds 2 % of
  its maximum (or three times the rest's noise, when that is larger); the
  frequency range is where 5 % to 95 % of the displacement's power lies
  (one Tukey-windowed periodogram), the amplitude is half the displacement's range.

The piston velocity is a Savitzky-Golay derivative (cubic, window about 1/8 of
the shortest excitation period, at least 5 samples), which differentiates
without the noise gain of a finite difference and without a phase shift. The
force's amplitude is taken after the same smoothing, so load-cell noise does
not inflate it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.ndimage import median_filter
from scipy.signal import periodogram, savgol_filter

from vscreen.identification.level_fit import switching_levels
from vscreen.model.errors import quote, quote_list
from vscreen.model.records import JsonRecord
from vscreen.model.signals import amplitude, dominant_frequency, roughness
from vscreen.pipeline.manifest import DamperTest, ManifestError
from vscreen.pipeline.rawio import (
    RawFormatError,
    RawTable,
    check_clipping,
    column_key,
    column_unit,
    is_temperature_unit,
    read_raw,
    repair_bad_samples,
    si_affine,
)

__all__ = [
    "DamperRecord",
    "DamperSegment",
    "DamperTestSummary",
    "SegmentSummary",
    "process_damper_test",
]


@dataclass(frozen=True)
class DamperSegment:
    """One current level of one record, steady window only. SI units."""

    level: float
    """Control level, in the test's ``level_unit`` (A or V)."""
    index: tuple[int, int]
    """Row range [start, stop) of the steady window in the raw file."""
    time: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    amplitude_m: float
    frequency_hz: float
    """Sine: the excitation's frequency; sweep, random: the median of the power [Hz]."""
    force_amplitude_n: float
    displacement_offset_m: float
    force_offset_n: float
    frequency_range_hz: tuple[float, float]
    """Where 5 % to 95 % of the displacement's power lies (sine: the frequency twice) [Hz]."""
    period_samples: int
    """Samples per period of a steady sine (0 for a sweep or random test)."""
    savgol_window: int
    """Window of the Savitzky-Golay velocity [samples]."""
    case: str = ""
    """The excitation case this segment belongs to (the test's, or its ``cases`` entry)."""
    level_series: np.ndarray | None = None
    """A level history (``segmentation = "level_history"``): the commanded level at each
    sample, in ``level_unit``; ``level`` is then NaN. None: the segment is at ``level``."""
    level_range: tuple[float, float] | None = None
    """A level history: the low and high level it switches between [level_unit]."""
    temperature_c: float | None = None
    """Mean of the test's ``temperature_channel`` over the window [°C]; None without one."""
    temperature_range_c: tuple[float, float] | None = None
    """Its least and greatest value over the window [°C]."""


@dataclass(frozen=True)
class SegmentSummary(JsonRecord):
    """One segment in ``vscreen ingest --json``."""

    level: float
    level_unit: str
    current_a: float | None
    """The level when the control is a current [A]; None for a voltage."""
    amplitude_mm: float
    frequency_hz: float
    frequency_range_hz: tuple[float, float]
    force_amplitude_n: float
    samples: int
    case: str = ""
    level_range: tuple[float, float] | None = None
    """A level history: the low and high level it switches between (``level`` NaN)."""
    temperature_c: float | None = None
    """Mean temperature over the window [°C] (the manifest's ``temperature_channel``)."""
    temperature_range_c: tuple[float, float] | None = None
    """Its least and greatest value over the window [°C]."""


@dataclass(frozen=True)
class DamperTestSummary(JsonRecord):
    """One damper test in ``vscreen ingest --json``."""

    name: str
    file: str
    """Path relative to the campaign folder."""
    sample_rate_hz: float
    excitation: str
    control: str
    segments: tuple[SegmentSummary, ...]


@dataclass(frozen=True)
class DamperRecord:
    """A processed MTS record: its segments, the raw table, and what was noticed."""

    test: DamperTest
    raw: RawTable
    segments: tuple[DamperSegment, ...]
    fs: float
    warnings: tuple[str, ...] = field(default=())

    def summary(self, root) -> DamperTestSummary:
        """The record without its arrays; ``root`` is the campaign folder."""
        return DamperTestSummary(
            name=self.test.name,
            file=str(self.test.file.relative_to(root)),
            sample_rate_hz=self.fs,
            excitation=self.test.excitation,
            control=self.test.control,
            segments=tuple(
                SegmentSummary(
                    level=s.level,
                    level_unit=self.test.level_unit,
                    current_a=s.level if self.test.control == "current_a" else None,
                    amplitude_mm=1e3 * s.amplitude_m,
                    frequency_hz=s.frequency_hz,
                    frequency_range_hz=s.frequency_range_hz,
                    force_amplitude_n=s.force_amplitude_n,
                    samples=s.index[1] - s.index[0],
                    case=s.case,
                    level_range=s.level_range,
                    temperature_c=s.temperature_c,
                    temperature_range_c=s.temperature_range_c,
                )
                for s in self.segments
            ),
        )


def _column(raw: RawTable, name: str, test: DamperTest) -> np.ndarray:
    key = column_key(raw, name)
    if key is None:
        raise ManifestError(
            f"{test.file}: damper_test {test.name!r}: channel {name!r} not in "
            f"the file (it has {quote_list(raw.columns)})"
        )
    return raw.columns[key]


def event_bounds(raw: RawTable) -> list[tuple[int, int]]:
    """Row spans of a logger file from each DAQ Start/Resume to its Pause/Stop (the last
    to the file's end where no Pause/Stop closes it)."""
    bounds = []
    start = 0
    for row, text in raw.events:
        t = text.lower()
        if "pause" in t or "stop" in t:
            bounds.append((start, row + 1))
        elif "resume" in t or "start" in t:
            start = row
    if raw.events and not (
        "pause" in raw.events[-1][1].lower() or "stop" in raw.events[-1][1].lower()
    ):
        bounds.append((start, len(raw.time)))
    return bounds


def _segments_by_events(raw: RawTable, test: DamperTest) -> list[tuple[int, int]]:
    bounds = event_bounds(raw)
    if not bounds:
        raise ManifestError(
            f"{test.file}: damper_test {test.name!r}: segmentation = 'events' "
            "but the file has no DAQ Pause/Resume events"
        )
    return bounds


LEVEL_STEP = 0.05
"""Smallest step between control levels a level channel is cut at [A or V]."""


def segments_by_level(
    i: np.ndarray, fs: float
) -> tuple[list[tuple[int, int, float]], list[tuple[int, int]]]:
    """Runs of constant control level in a commanded or measured level channel.

    The channel is smoothed by a 0.1 s moving median, so a measured current's noise
    and ripple do not split a level; a run ends where the smoothed channel leaves the
    level it started at by more than half a step, the step being :data:`LEVEL_STEP`
    or six times the channel's noise (robust, about the median), whichever is larger.
    Runs shorter than 1 s (transitions, a coil's rise) are not segments; each run's
    level is the median of the channel over it. Returns the runs kept, as (start, end,
    level), and the row ranges of those left out.
    """
    w = max(3, int(0.1 * fs) | 1)
    smooth = median_filter(i, size=w, mode="nearest")
    noise = 1.4826 * float(np.median(np.abs(i - smooth)))
    half = 0.5 * max(LEVEL_STEP, 6.0 * noise)
    cuts, ref, values = [0], float(np.median(smooth[:w])), smooth.tolist()
    for k, value in enumerate(values):
        if abs(value - ref) > half:
            cuts.append(k)
            ref = float(np.median(smooth[k : k + w]))  # settled, not the edge's value
    cuts.append(i.size)
    out: list[tuple[int, int, float]] = []
    short: list[tuple[int, int]] = []
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        if b - a < fs:
            short.append((a, b))
            continue
        level = float(np.median(i[a:b]))
        if out and out[-1][1] == a and abs(out[-1][2] - level) < half:
            a = out.pop()[0]  # one level cut by a passing excursion: one run again
            level = float(np.median(i[a:b]))
        out.append((a, b, level))
    return out, short


def _moving(x: np.ndarray, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Centred moving mean and mean square over ``w`` samples (fewer at the ends)."""
    c1 = np.concatenate([[0.0], np.cumsum(x)])
    c2 = np.concatenate([[0.0], np.cumsum(x * x)])
    i = np.arange(x.size)
    lo, hi = np.maximum(i - w // 2, 0), np.minimum(i - w // 2 + w, x.size)
    n = hi - lo
    return (c1[hi] - c1[lo]) / n, (c2[hi] - c2[lo]) / n


def _moving_std(x: np.ndarray, w: int) -> np.ndarray:
    """Centred moving standard deviation about the moving mean: ~0 at rest anywhere."""
    m, m2 = _moving(x - np.median(x), w)
    return np.sqrt(np.maximum(m2 - m * m, 0.0))


def _steady_window(x: np.ndarray, period: int) -> tuple[int, int] | None:
    """Steady sine: where the moving deviation over a period exceeds half its maximum,
    less one period at each end."""
    if x.size < 3 * period:
        return None
    on = np.flatnonzero(_moving_std(x, period) > 0.5 * _moving_std(x, period).max())
    a, b = int(on[0]) + period, int(on[-1]) + 1 - period
    return (a, b) if b - a >= 2 * period else None


ONE_WAY = 0.2
"""A sweep or random record whose mean sign of velocity exceeds this (60 % of the time
one way) biases its automatic force offset, with a warning [-]."""
MOTION_WINDOW_S = 0.2
"""Window of the moving velocity RMS that finds a sweep's or random test's motion [s]."""


def motion_window(x: np.ndarray, fs: float) -> tuple[int, int] | None:
    """Sweep or random test: first to last sample of motion of the displacement ``x``
    (rest trimmed), from its coarse velocity; None without such motion."""
    window = max(5, int(0.02 * fs) | 1)
    if x.size <= window:
        return None
    return _moving_window(savgol_filter(x, window, 3, deriv=1, delta=1 / fs), fs)


def _moving_window(v: np.ndarray, fs: float) -> tuple[int, int] | None:
    """Sweep or random test: first to last sample of motion (rest trimmed)."""
    w = max(int(MOTION_WINDOW_S * fs), 5)
    if v.size < 2 * w:
        return None
    _, ms = _moving(v, w)
    r = np.sqrt(ms)
    quiet = r[r < 0.02 * r.max()]
    threshold = max(0.02 * r.max(), 3.0 * float(np.median(quiet)) if quiet.size else 0.0)
    on = np.flatnonzero(r > threshold)
    # the centred window crosses a small threshold about half a window before
    # the motion starts and after it ends
    a = min(int(on[0]) + w // 2, v.size) if on[0] > 0 else 0
    b = max(int(on[-1]) + 1 - w // 2, a) if on[-1] < v.size - 1 else v.size
    return (a, b) if b - a >= w else None


def _power_band(x: np.ndarray, fs: float) -> tuple[float, float, float]:
    """Frequencies below which 5 %, 50 % and 95 % of the displacement's power lie [Hz]."""
    # one periodogram of the whole window: Welch's tapered segments would
    # under-weight a sweep's first and last frequencies
    f, p = periodogram(x - np.mean(x), fs=fs, window=("tukey", 0.1))
    c = np.cumsum(p[1:])
    c /= c[-1]
    lo, mid, hi = (float(f[1:][np.searchsorted(c, q)]) for q in (0.05, 0.5, 0.95))
    return lo, mid, hi


def _spans_from_events(raw: RawTable, test: DamperTest) -> list[tuple[int, int, float]]:
    bounds = _segments_by_events(raw, test)
    if len(bounds) != len(test.levels):
        # a file cut short loses its last levels: say so, not only the consequence
        short = [w.partition(": ")[2] for w in raw.warnings if "Sample Count" in w]
        hint = (
            f" ({short[0]}: is the file cut short?)"
            if short and len(bounds) < len(test.levels)
            else f"; vscreen inspect {test.file.name} lists them and where the piston moves"
            " (a segment without a test: cut the file with segmentation = 'schedule')"
        )
        raise ManifestError(
            f"{test.file}: damper_test {test.name!r}: the file has "
            f"{len(bounds)} segments between DAQ events, the manifest lists "
            f"{len(test.levels)} levels{hint}"
        )
    return [(a, b, c) for (a, b), c in zip(bounds, test.levels, strict=True)]


def _spans_from_schedule(raw: RawTable, test: DamperTest) -> list[tuple[int, int, float]]:
    spans = []
    for (t0, t1), c in zip(test.schedule_s, test.levels, strict=True):
        a, b = np.searchsorted(raw.time, [t0, t1])
        spans.append((int(a), int(b), c))
    return spans


def level_tolerance(levels) -> float:
    """How far a level channel may read from the manifest's levels [A or V]: a measured
    channel within 5 % of the largest level (a sensor's offset and gain), at least
    :data:`LEVEL_STEP`."""
    return max(LEVEL_STEP, 0.05 * max(abs(v) for v in levels))


SHORT_RUN = 0.25
"""A run of one level between 0.25 s and 1 s long is not a transition: left out of
the segments with a warning [s]."""


def _spans_from_current(
    raw: RawTable, test: DamperTest, fs: float, warnings: list[str]
) -> list[tuple[int, int, float]]:
    cur = test.current_scale * _column(raw, test.current_channel, test)
    spans, short = segments_by_level(cur, fs)
    unit = test.level_unit
    at = f"{test.file}: damper_test {test.name!r}: level channel {test.current_channel!r}"
    if not spans and len(short) < 2:
        raise ManifestError(
            f"{at} holds no level for 1 s or more: the record lasts {cur.size / fs:.2g} s"
        )
    if not spans:
        runs = np.array([b - a for a, b in short]) / fs
        lo, hi = np.percentile(cur, [1, 99])
        raise ManifestError(
            f"{at} holds no level for 1 s or more: it changes level {len(short) - 1} "
            f"times, every {np.median(runs):.2g} s at the median, between {lo:.3g} and "
            f"{hi:.3g} {unit}: a test whose level switches during the record (a "
            "random-voltage test) is not cut into levels; give segmentation = "
            "'level_history' to fit and predict it along its level, or, if the channel is "
            "not the control level, give the level with segmentation = 'file'"
        )
    left = [(a, b) for a, b in short if b - a >= SHORT_RUN * fs]
    if left:
        warnings.append(
            f"{at}: {len(left)} runs of one level shorter than 1 s (lines "
            f"{raw.line(left[0][0])}-{raw.line(left[0][1] - 1)} the first; "
            f"{sum(b - a for a, b in left) / fs:.3g} s in all) are left out of the segments"
        )
    if not test.levels:
        return spans
    if len(spans) != len(test.levels):
        found = ", ".join(f"{round(c, 2) + 0.0:g}" for _, _, c in spans)
        raise ManifestError(
            f"{at} shows {len(spans)} levels of at least 1 s "
            f"({found or 'none'} {unit}), the manifest lists {len(test.levels)}"
        )
    # the manifest names the set-points; the channel must agree
    tol = level_tolerance(test.levels)
    for (a, b, measured), listed in zip(spans, test.levels, strict=True):
        if abs(measured - listed) > tol:
            raise ManifestError(
                f"{test.file}: damper_test {test.name!r}: {raw.rows(a, b)}: level channel "
                f"reads {measured:.3f} {unit}, the manifest lists {listed:g} {unit}"
            )
    return [(a, b, c) for (a, b, _), c in zip(spans, test.levels, strict=True)]


def _spans(
    raw: RawTable, test: DamperTest, fs: float, warnings: list[str]
) -> list[tuple[int, int, float]]:
    """Row ranges [a, b) and currents [A] of the segments, by the manifest's segmentation."""
    if test.segmentation == "events":
        return _spans_from_events(raw, test)
    if test.segmentation == "schedule":
        return _spans_from_schedule(raw, test)
    if test.segmentation == "file":
        return [(0, raw.time.size, test.levels[0])]
    if test.segmentation == "level_history":
        return [(0, raw.time.size, math.nan)]
    return _spans_from_current(raw, test, fs, warnings)


def _level_history(raw: RawTable, test: DamperTest) -> tuple[np.ndarray, tuple[float, float]]:
    """The commanded level at each row of a level-history record [level unit], and the
    low and high level it switches between (the manifest's, or the channel's 1st and 99th
    percentiles); refused where it does not switch or disagrees with the manifest."""
    level = test.current_scale * _column(raw, test.current_channel, test)
    at = f"{test.file}: damper_test {test.name!r}: level channel {test.current_channel!r}"
    unit = test.level_unit
    if not np.all(np.isfinite(level)):
        bad = int(np.flatnonzero(~np.isfinite(level))[0])
        raise RawFormatError(f"{at}: line {raw.line(bad)} has no level (NaN)")
    lo, hi = switching_levels(level)
    if hi - lo < LEVEL_STEP:
        raise ManifestError(
            f"{at} stays at {np.median(level):.3g} {unit} (within {hi - lo:.2g} {unit}): "
            "it is a record at one level; give segmentation = 'file' or 'current_channel'"
        )
    if test.levels:
        tol = level_tolerance(test.levels)
        if abs(lo - test.levels[0]) > tol or abs(hi - test.levels[1]) > tol:
            raise ManifestError(
                f"{at} switches between {lo:g} and {hi:g} {unit}, the manifest lists "
                f"{test.levels[0]:g} and {test.levels[1]:g} {unit}"
            )
        lo, hi = test.levels
    return level, (lo, hi)


def _scaled_channels(raw: RawTable, test: DamperTest, warnings: list[str]):
    """Force [N] and displacement [m] of a record (bad samples repaired, clipping and
    duplicates refused), and why the two channels look swapped ('' where they do not)."""
    for name, si, what in (
        (test.force_channel, "N", "force"),
        (test.displacement_channel, "m", "displacement"),
    ):
        unit = column_unit(raw, name)
        # volts (a logger's, scaled by the manifest) or the quantity's own unit
        if unit and si_affine(unit)[0] not in (si, "V"):
            raise ManifestError(
                f"{test.file}: damper_test {test.name!r}: {what}_channel {name!r} is in "
                f"{quote(unit)}, not a {what} (or a voltage): name the {what} column"
            )
    fraw, xraw = (
        repair_bad_samples(_column(raw, name, test), name, raw, warnings)
        for name in (test.force_channel, test.displacement_channel)
    )
    if test.force_channel == test.displacement_channel or np.array_equal(fraw, xraw):
        raise ManifestError(
            f"{test.file}: damper_test {test.name!r}: force and displacement "
            "channels carry identical data (duplicated channel?)"
        )
    for name, col, limits, si in (
        (test.force_channel, fraw, test.force_limits, (test.force_scale, "N")),
        (test.displacement_channel, xraw, test.displacement_limits, (test.displacement_scale, "m")),
    ):
        check_clipping(col, name, raw, limits, si)
    force = test.force_sign * test.force_scale * (fraw - (test.force_offset or 0.0))
    disp = test.displacement_scale * (xraw - (test.displacement_offset or 0.0))
    return force, disp, swapped_channels(test, fraw, xraw)


FEW_SAMPLES = 16
"""Below this many samples per period (a sweep or random test: of its band's top),
the velocity is a quintic Savitzky-Golay derivative over 7 samples instead of a cubic
one over an eighth of a period (at least 5) [-]."""


UNIT_RATIO = 5.0
"""A segment's measured amplitude this many times the manifest's amplitude_mm, or
less than its inverse, is refused as a unit error (mm for m is 1000, cm 10, inches
25.4); a smaller difference, beyond 20 %, is a warning (a machine that delivered 1.62
of a nominal 2 mm, a stroke given for an amplitude) [-]."""


DISSIPATION_MIN = 0.1
"""A damper's record dissipates: -integral(F v) / integral(|F v|) over its window is
0.96-1 on every shipped record. Below this (a spring's force, force and displacement
channels swapped) a warning; below minus twice this (a force pushing the piston along
its motion) the force sign is the other way round: an error [-]."""


ROUGHER = 3.0
"""Least ratio of two channels' roughnesses (:func:`vscreen.model.signals.roughness`)
that tells a displacement (the smoother) from a damper's force: inspect's guess of
unnamed channels, ingest's warning that the manifest's two look swapped [-] (the UTFSM
files, named right: the force 3.8-80 times the rougher)."""


def swapped_channels(test: DamperTest, fraw: np.ndarray, xraw: np.ndarray) -> str:
    """Why the manifest's force and displacement channels look swapped ('' where they do
    not): the force channel :data:`ROUGHER` times smoother than the displacement's."""
    rf, rx = roughness(fraw), roughness(xraw)
    if not (rf > 0 and rx >= ROUGHER * rf):
        return ""
    return (
        f"force_channel {test.force_channel!r} moves {rx / rf:.0f}x more smoothly than "
        f"displacement_channel {test.displacement_channel!r}"
    )


def dissipated_share(f: np.ndarray, v: np.ndarray) -> float:
    """-sum(F v) / sum(|F v|) [-]: 1 for a force wholly against the piston's velocity
    (vscreen's sign), -1 for one wholly along it, ~0 for one doing no work."""
    work = float(np.sum(np.abs(f * v)))
    return -float(np.sum(f * v)) / work if work > 0 else 1.0


def _check_dissipation(
    f, v, test: DamperTest, where: str, name: str, warnings: list[str], swapped: str = ""
):
    """Refuse a force sign that makes the damper put energy in; warn where it does no work.

    vscreen's force is the damper's force on the piston, against its motion: F v < 0.
    ``swapped``: why the channels look swapped (:func:`swapped_channels`), said first.
    """
    d = dissipated_share(f, v)
    if d < -2 * DISSIPATION_MIN:
        fix = f"set force_sign = {-test.force_sign:g} for damper_test {test.name!r}"
        raise ManifestError(
            f"{where}: the force pushes the piston along its motion ({-d:.0%} of its work "
            "puts energy in, which a damper cannot): "
            + (
                f"its force and displacement channels look swapped ({swapped}): swap them"
                f" in damper_test {test.name!r} (else {fix})"
                if swapped
                else f"the file's force is signed the other way round ({fix}), or its "
                "force and displacement channels are swapped"
            )
        )
    if d < DISSIPATION_MIN:
        warnings.append(
            f"{name} dissipates {round(100 * d) + 0:d} % of its force's work (a damper's "
            "records here 96-100 %): a spring's force, or force and displacement channels "
            "swapped?"
        )


def _segment(
    raw: RawTable,
    test: DamperTest,
    span: tuple[int, int, float],
    force: np.ndarray,
    disp: np.ndarray,
    fs: float,
    warnings: list[str],
    k: int = 0,
    history: tuple[np.ndarray, tuple[float, float]] | None = None,
    swapped: str = "",
) -> DamperSegment:
    """Segment ``k``, at one control level (or along the level ``history`` of
    :func:`_level_history`): window of motion, offsets, piston velocity, amplitudes
    (``swapped``: why the channels look swapped, for the dissipation's error)."""
    a, b, level = span
    case, frequency_hz, amplitude_mm = test.nominal(k)
    lines = raw.rows(a, b)
    unit = test.level_unit
    label = (
        f"{level:g} {unit}"
        if history is None
        else "{:g}-{:g} {} level history".format(*history[1], unit)
    )
    where = f"{raw.path}: {lines}: {label} segment"
    sine = test.excitation == "sine"
    if sine:
        period = max(int(round(fs / frequency_hz)), 4)
        w = _steady_window(disp[a:b], period)
        if w is None:
            raise RawFormatError(f"{where}: no steady excitation of at least two periods")
        window = max(5, int(round(period / 8)) | 1)
    else:
        short = max(5, int(0.02 * fs) | 1, 2 * int(MOTION_WINDOW_S * fs))
        if b - a < short:
            raise RawFormatError(f"{where}: {b - a} samples, too short to find its motion")
        w = motion_window(disp[a:b], fs)
        if w is None:
            raise RawFormatError(
                f"{where}: no motion of at least {MOTION_WINDOW_S:g} s above the rest's noise"
            )
        period = 0
    i0, i1 = a + w[0], a + w[1]
    x = disp[i0:i1]
    f = force[i0:i1]
    if sine:
        freq = dominant_frequency(x, fs)
        band = (freq, freq)
        # Offsets: means over whole periods. A median would land on one plateau
        # of a square-ish MR force (1.2 kN off at 1 A), a partial period biases a mean.
        whole = max(int(round(int((i1 - i0) * freq / fs) * fs / freq)), 1)
    else:
        lo, freq, hi = _power_band(x, fs)
        band = (lo, hi)
        window = max(5, int(round(fs / hi / 8)) | 1)
        whole = x.size
    x0 = float(np.mean(x[:whole])) if test.displacement_offset is None else 0.0
    f0 = float(np.mean(f[:whole])) if test.force_offset is None else 0.0
    x = x - x0
    f = f - f0
    # a cubic over 5 samples of a 5-sample period gives 7 % too little speed (a 100 Hz
    # rig at 20 Hz); a quintic over 7 gives 2 %, 0.4 % at 7 samples a period
    few = (period or fs / band[1]) < FEW_SAMPLES
    v = savgol_filter(disp[a:b], *((7, 5) if few else (window, 3)), deriv=1, delta=1.0 / fs)
    v = v[w[0] : w[1]]
    amp = amplitude(x, period) if sine else 0.5 * float(np.ptp(x))
    f_amp = savgol_filter(f, window, 3)
    f_amp = amplitude(f_amp, period) if sine else 0.5 * float(np.ptp(f_amp))
    name = f"{raw.path.name}: {label} segment"
    _check_dissipation(f, v, test, where, name, warnings, swapped)
    one_way = float(np.mean(np.sign(v)))
    if not sine and test.force_offset is None and abs(one_way) > ONE_WAY:
        # an MR force is about F_y sign(v): its mean over the window is F_y times this
        warnings.append(
            f"{name} moves toward {'positive' if one_way > 0 else 'negative'} displacement "
            f"{50 * (1 + abs(one_way)):.0f} % of the time: the force offset, the window's "
            "mean force, carries that share of the damper's force; give force_offset (file "
            "units) if the file's is known"
        )
    if frequency_hz is not None and not (
        band[0] - 0.1 * frequency_hz <= frequency_hz <= band[1] + 0.1 * frequency_hz
    ):
        warnings.append(
            f"{name} oscillates at {freq:.3g} Hz, the manifest says {frequency_hz:g} Hz"
        )
    ratio = amp / (1e-3 * amplitude_mm) if amplitude_mm is not None else 1.0
    if not 1 / UNIT_RATIO < ratio < UNIT_RATIO:
        fix = (
            f"fix displacement_scale (now {test.displacement_scale:g} m per file unit; "
            f"{test.displacement_scale / ratio:.3g} would give {amplitude_mm:g} mm) or "
            f"amplitude_mm of damper_test {test.name!r}"
        )
        raise ManifestError(
            f"{where}: amplitude {1e3 * amp:.3g} mm, {ratio:.3g} times the manifest's "
            f"{amplitude_mm:g} mm: "
            + (
                f"its force and displacement channels look swapped ({swapped}): swap them "
                f"(else {fix})"
                if swapped
                else f"a unit error: {fix}"
            )
        )
    if abs(ratio - 1) > 0.2:
        warnings.append(
            f"{name} has amplitude {1e3 * amp:.3g} mm, the manifest says "
            f"{amplitude_mm:g} mm (check displacement_scale)"
        )
    return DamperSegment(
        level=float(level),
        index=(i0, i1),
        time=raw.time[i0:i1] - raw.time[i0],
        displacement=x,
        velocity=v,
        force=f,
        amplitude_m=amp,
        frequency_hz=freq,
        force_amplitude_n=f_amp,
        displacement_offset_m=x0,
        force_offset_n=f0,
        frequency_range_hz=band,
        period_samples=period,
        savgol_window=window,
        case=case,
        level_series=None if history is None else history[0][i0:i1].copy(),
        level_range=None if history is None else history[1],
    )


def _temperature(raw: RawTable, test: DamperTest) -> np.ndarray | None:
    """The test's temperature channel [°C], or None without one."""
    if test.temperature_channel is None:
        return None
    col = _column(raw, test.temperature_channel, test)
    unit = column_unit(raw, test.temperature_channel)
    if not is_temperature_unit(unit):
        raise ManifestError(
            f"{test.file}: damper_test {test.name!r}: temperature_channel "
            f"{test.temperature_channel!r} is in {quote(unit or 'no unit')}; name a column "
            "in °C, °F or K (the unit in its header, e.g. 'Temperature (C)')"
        )
    return col


def _with_temperature(
    seg: DamperSegment, temp: np.ndarray | None, raw: RawTable, warnings: list[str]
) -> DamperSegment:
    """The segment with its window's temperature; missing samples are said, not hidden."""
    if temp is None:
        return seg
    i0, i1 = seg.index
    window = temp[i0:i1]
    ok = np.isfinite(window)
    where = f"{raw.path.name}: {raw.rows(i0, i1)}: temperature"
    if not ok.any():
        warnings.append(f"{where}: no value in the segment's window; none recorded")
        return seg
    if not ok.all():
        warnings.append(
            f"{where}: {int((~ok).sum())} of {ok.size} samples missing; the mean is of the others"
        )
    good = window[ok]
    return replace(
        seg,
        temperature_c=float(np.mean(good)),
        temperature_range_c=(float(good.min()), float(good.max())),
    )


def process_damper_test(test: DamperTest) -> DamperRecord:
    """Read, check, scale and segment one damper record of the manifest."""
    raw = read_raw(
        test.file,
        test.format,
        test.columns,
        test.matrix,
        test.sample_rate_hz,
        test.time_column,
        test.sheet,
        test.resample_hz,
    )
    warnings = list(raw.warnings)
    dt = np.diff(raw.time)
    # time stamps rounded to a clock tick (3333 and 3334 us at 300 Hz): without gaps
    # the mean step is the rate, the median one tick off
    gaps = dt.max() > 1.5 * np.median(dt)
    fs = 1.0 / float(np.median(dt) if gaps else (raw.time[-1] - raw.time[0]) / dt.size)
    if test.sample_rate_hz is not None and abs(fs - test.sample_rate_hz) > 1e-3 * fs:
        raise ManifestError(
            f"{test.file}: damper_test {test.name!r}: the file samples at "
            f"{fs:g} Hz, the manifest says sample_rate_hz = "
            f"{test.sample_rate_hz:g}"
        )
    force, disp, swapped = _scaled_channels(raw, test, warnings)
    history = _level_history(raw, test) if test.segmentation == "level_history" else None
    temp = _temperature(raw, test)
    segments = tuple(
        _with_temperature(
            _segment(raw, test, span, force, disp, fs, warnings, k, history, swapped),
            temp,
            raw,
            warnings,
        )
        for k, span in enumerate(_spans(raw, test, fs, warnings))
    )
    if swapped:
        warnings.append(
            f"{test.file.name}: damper_test {test.name!r}: {swapped}, as a displacement "
            "does (a damper's force turns sharply at the reversals): are the two swapped?"
        )
    return DamperRecord(test=test, raw=raw, segments=segments, fs=fs, warnings=tuple(warnings))
