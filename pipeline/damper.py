"""MTS damper records: channels to SI, segmentation by current, piston velocity.

Each record of the manifest is read (:mod:`vscreen.pipeline.rawio`), its force
and displacement channels are scaled (``value = scale (raw - offset)``), split
into one segment per current level, and within each segment the steady
excitation window is found: the span where the moving RMS of the displacement
over one period stays above half its maximum, less one period at each end (the
test machine's ramps). The piston velocity is a Savitzky-Golay derivative
(cubic, window about 1/8 of the excitation period, at least 5 samples), which
differentiates without the noise gain of a finite difference and without a
phase shift. Amplitudes are medians over whole periods of each period's half
peak-to-peak range; the force's is taken after the same Savitzky-Golay
smoothing, so load-cell noise does not inflate it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import savgol_filter

from vscreen.model.errors import quote_list
from vscreen.model.records import JsonRecord
from vscreen.model.signals import amplitude, dominant_frequency
from vscreen.pipeline.manifest import DamperTest, ManifestError
from vscreen.pipeline.rawio import (
    RawFormatError,
    RawTable,
    check_clipping,
    read_raw,
    repair_bad_samples,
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

    current_a: float
    index: tuple[int, int]
    """Row range [start, stop) of the steady window in the raw file."""
    time: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    amplitude_m: float
    frequency_hz: float
    force_amplitude_n: float
    displacement_offset_m: float
    force_offset_n: float


@dataclass(frozen=True)
class SegmentSummary(JsonRecord):
    """One segment in ``vscreen ingest --json``."""

    current_a: float
    amplitude_mm: float
    frequency_hz: float
    force_amplitude_n: float
    samples: int


@dataclass(frozen=True)
class DamperTestSummary(JsonRecord):
    """One damper test in ``vscreen ingest --json``."""

    name: str
    file: str
    """Path relative to the campaign folder."""
    sample_rate_hz: float
    segments: tuple[SegmentSummary, ...]


@dataclass(frozen=True)
class DamperRecord:
    """A processed MTS record: its segments, the raw table, and what was noticed."""

    test: DamperTest
    raw: RawTable
    segments: tuple[DamperSegment, ...]
    fs: float
    savgol_window: int
    warnings: tuple[str, ...] = field(default=())

    def summary(self, root) -> DamperTestSummary:
        """The record without its arrays; ``root`` is the campaign folder."""
        return DamperTestSummary(
            name=self.test.name,
            file=str(self.test.file.relative_to(root)),
            sample_rate_hz=self.fs,
            segments=tuple(
                SegmentSummary(
                    current_a=s.current_a,
                    amplitude_mm=1e3 * s.amplitude_m,
                    frequency_hz=s.frequency_hz,
                    force_amplitude_n=s.force_amplitude_n,
                    samples=s.index[1] - s.index[0],
                )
                for s in self.segments
            ),
        )


def _column(raw: RawTable, name: str, test: DamperTest) -> np.ndarray:
    if name not in raw.columns:
        raise ManifestError(
            f"{test.file}: damper_test {test.name!r}: channel {name!r} not in "
            f"the file (it has {quote_list(raw.columns)})"
        )
    return raw.columns[name]


def _segments_by_events(raw: RawTable, test: DamperTest) -> list[tuple[int, int]]:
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
    if not bounds:
        raise ManifestError(
            f"{test.file}: damper_test {test.name!r}: segmentation = 'events' "
            "but the file has no DAQ Pause/Resume events"
        )
    return bounds


def _segments_by_current(i: np.ndarray, fs: float) -> list[tuple[int, int, float]]:
    """Runs of constant commanded current (steps > 0.02 A), shorter than 1 s ignored."""
    level = np.round(i / 0.05) * 0.05
    edges = np.flatnonzero(np.abs(np.diff(level)) > 0.02) + 1
    cuts = np.concatenate([[0], edges, [i.size]])
    out = []
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        if b - a >= fs:
            out.append((int(a), int(b), float(np.median(i[a:b]))))
    return out


def _steady_window(x: np.ndarray, period: int) -> tuple[int, int] | None:
    if x.size < 3 * period:
        return None
    d = x - np.median(x)
    kernel = np.ones(period) / period
    rms = np.sqrt(np.convolve(d * d, kernel, mode="same"))
    on = rms > 0.5 * rms.max()
    idx = np.flatnonzero(on)
    a, b = int(idx[0]) + period, int(idx[-1]) + 1 - period
    return (a, b) if b - a >= 2 * period else None


def _spans_from_events(raw: RawTable, test: DamperTest) -> list[tuple[int, int, float]]:
    bounds = _segments_by_events(raw, test)
    if len(bounds) != len(test.currents_a):
        raise ManifestError(
            f"{test.file}: damper_test {test.name!r}: the file has "
            f"{len(bounds)} segments between DAQ events, the manifest lists "
            f"{len(test.currents_a)} currents"
        )
    return [(a, b, c) for (a, b), c in zip(bounds, test.currents_a, strict=True)]


def _spans_from_schedule(raw: RawTable, test: DamperTest) -> list[tuple[int, int, float]]:
    spans = []
    for (t0, t1), c in zip(test.schedule_s, test.currents_a, strict=True):
        a, b = np.searchsorted(raw.time, [t0, t1])
        spans.append((int(a), int(b), c))
    return spans


def _spans_from_current(raw: RawTable, test: DamperTest, fs: float) -> list[tuple[int, int, float]]:
    cur = test.current_scale * _column(raw, test.current_channel, test)
    spans = _segments_by_current(cur, fs)
    if not test.currents_a:
        return spans
    if len(spans) != len(test.currents_a):
        raise ManifestError(
            f"{test.file}: damper_test {test.name!r}: current channel shows "
            f"{len(spans)} levels, the manifest lists {len(test.currents_a)}"
        )
    # the manifest names the set-points; the channel must agree
    for (a, b, measured), listed in zip(spans, test.currents_a, strict=True):
        if abs(measured - listed) > 0.05:
            raise ManifestError(
                f"{test.file}: damper_test {test.name!r}: lines {raw.line(a)}-"
                f"{raw.line(b - 1)}: current channel reads {measured:.3f} A, the "
                f"manifest lists {listed:g} A"
            )
    return [(a, b, c) for (a, b, _), c in zip(spans, test.currents_a, strict=True)]


def _spans(raw: RawTable, test: DamperTest, fs: float) -> list[tuple[int, int, float]]:
    """Row ranges [a, b) and currents [A] of the segments, by the manifest's segmentation."""
    if test.segmentation == "events":
        return _spans_from_events(raw, test)
    if test.segmentation == "schedule":
        return _spans_from_schedule(raw, test)
    return _spans_from_current(raw, test, fs)


def _scaled_channels(raw: RawTable, test: DamperTest, warnings: list[str]):
    """Force [N] and displacement [m] of a record: bad samples repaired, clipping and
    duplicates refused."""
    fraw, xraw = (
        repair_bad_samples(_column(raw, name, test), name, raw, warnings)
        for name in (test.force_channel, test.displacement_channel)
    )
    if test.force_channel == test.displacement_channel or np.array_equal(fraw, xraw):
        raise ManifestError(
            f"{test.file}: damper_test {test.name!r}: force and displacement "
            "channels carry identical data (duplicated channel?)"
        )
    for name, col in ((test.force_channel, fraw), (test.displacement_channel, xraw)):
        check_clipping(col, name, raw)
    force = test.force_sign * test.force_scale * (fraw - (test.force_offset or 0.0))
    disp = test.displacement_scale * (xraw - (test.displacement_offset or 0.0))
    return force, disp


def _segment(
    raw: RawTable,
    test: DamperTest,
    span: tuple[int, int, float],
    force: np.ndarray,
    disp: np.ndarray,
    fs: float,
    period: int,
    window: int,
    warnings: list[str],
) -> DamperSegment:
    """One current level: steady window, offsets, piston velocity, amplitudes."""
    a, b, current = span
    w = _steady_window(disp[a:b], period)
    if w is None:
        raise RawFormatError(
            f"{raw.path}: lines {raw.line(a)}-{raw.line(b - 1)}: no steady "
            f"excitation of at least two periods in the {current:g} A "
            "segment"
        )
    i0, i1 = a + w[0], a + w[1]
    x = disp[i0:i1]
    f = force[i0:i1]
    freq = dominant_frequency(x, fs)
    # Offsets: means over whole periods. A median would land on one plateau
    # of a square-ish MR force (1.2 kN off at 1 A), a partial period biases a mean.
    whole = max(int(round(int((i1 - i0) * freq / fs) * fs / freq)), 1)
    x0 = float(np.mean(x[:whole])) if test.displacement_offset is None else 0.0
    f0 = float(np.mean(f[:whole])) if test.force_offset is None else 0.0
    x = x - x0
    f = f - f0
    v = savgol_filter(disp[a:b], window, 3, deriv=1, delta=1.0 / fs)[w[0] : w[1]]
    if abs(freq - test.frequency_hz) > 0.1 * test.frequency_hz:
        warnings.append(
            f"{raw.path.name}: {current:g} A segment oscillates at {freq:.3g} Hz,"
            f" the manifest says {test.frequency_hz:g} Hz"
        )
    amp = amplitude(x, period)
    if abs(amp - 1e-3 * test.amplitude_mm) > 0.2 * 1e-3 * test.amplitude_mm:
        warnings.append(
            f"{raw.path.name}: {current:g} A segment has amplitude "
            f"{1e3 * amp:.3g} mm, the manifest says {test.amplitude_mm:g} mm "
            "(check displacement_scale)"
        )
    return DamperSegment(
        current_a=float(current),
        index=(i0, i1),
        time=raw.time[i0:i1] - raw.time[i0],
        displacement=x,
        velocity=v,
        force=f,
        amplitude_m=amp,
        frequency_hz=freq,
        force_amplitude_n=amplitude(savgol_filter(f, window, 3), period),
        displacement_offset_m=x0,
        force_offset_n=f0,
    )


def process_damper_test(test: DamperTest) -> DamperRecord:
    """Read, check, scale and segment one MTS record of the manifest."""
    raw = read_raw(test.file, test.format)
    warnings = list(raw.warnings)
    fs = 1.0 / float(np.median(np.diff(raw.time)))
    if test.sample_rate_hz is not None and abs(fs - test.sample_rate_hz) > 1e-3 * fs:
        raise ManifestError(
            f"{test.file}: damper_test {test.name!r}: the file samples at "
            f"{fs:g} Hz, the manifest says sample_rate_hz = "
            f"{test.sample_rate_hz:g}"
        )
    force, disp = _scaled_channels(raw, test, warnings)
    period = max(int(round(fs / test.frequency_hz)), 4)
    window = max(5, int(round(period / 8)) | 1)
    segments = tuple(
        _segment(raw, test, span, force, disp, fs, period, window, warnings)
        for span in _spans(raw, test, fs)
    )
    return DamperRecord(
        test=test,
        raw=raw,
        segments=segments,
        fs=fs,
        savgol_window=window,
        warnings=tuple(warnings),
    )
