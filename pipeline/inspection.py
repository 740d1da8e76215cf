"""``vscreen inspect FILE``: what ingest reads in one raw file, before a manifest exists.

For the first file of a new rig: the format found, the time base, every column with
its unit (as written, and whether vscreen converts it), its range and missing
values, the reader's warnings, and a manifest entry to start from: a
``[[damper_test]]``, its channels guessed from the column names and units, or, for a
logger's accelerometer log (four channels or more, none named a force or a
displacement; or ``kind="screen_run"``), a ``[[screen_run]]`` with the rest window
found at the log's start or end and the ``[[accelerometer]]`` tables to fill in.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vscreen.model.records import JsonRecord
from vscreen.model.signals import band_share, dominant_frequency, robust_std, roughness
from vscreen.pipeline.damper import (
    DISSIPATION_MIN,
    ROUGHER,
    dissipated_share,
    event_bounds,
    motion_window,
    segments_by_level,
)
from vscreen.pipeline.rawio import (
    is_temperature_unit,
    known_unit,
    read_raw,
    si_affine,
    split_unit,
)

__all__ = ["ColumnSummary", "FileInspection", "inspect_file"]

FORCE_WORDS = ("forc", "força", "load", "kraft", "fuerza", "carga", "effort", "last")
"""Words (any case, any language the rigs use) of a force column's name."""

DISPLACEMENT_WORDS = (
    "displacement",
    "disp",
    "dist",
    "desloc",
    "position",
    "stroke",
    "extension",
    "weg",
    "desplazamiento",
    "posicion",
    "déplacement",
    "deplacement",
    "lvdt",
)
"""Words of a displacement column's name."""


@dataclass(frozen=True)
class ColumnSummary(JsonRecord):
    """One column of a raw file as ingest reads it."""

    name: str
    """The name a manifest gives it (``Force (N)`` where the file has Force in two units)."""
    unit: str
    """The unit as written ('' when none)."""
    si_unit: str
    """What the values below are in: the SI unit, the file's unit (not converted), or
    'file units' (no unit given)."""
    minimum: float
    maximum: float
    missing: int
    """Samples that are not numbers (NaN, empty, text)."""
    usable: str
    """'' when a channel may use it, else why not."""


@dataclass(frozen=True)
class FileInspection(JsonRecord):
    """What :func:`inspect_file` found (``vscreen inspect --json``)."""

    file: str
    format: str
    samples: int
    sample_rate_hz: float
    duration_s: float
    started: str
    """The first time stamp's date and time (ISO), '' when the file has none."""
    header: dict[str, str]
    events: int
    columns: tuple[ColumnSummary, ...]
    force_channel: str
    """The column guessed to be the force ('' when none)."""
    displacement_channel: str
    """The column guessed to be the displacement ('' when none)."""
    warnings: tuple[str, ...]
    manifest: str
    """A ``[[damper_test]]`` entry to start from."""
    temperature_channel: str = ""
    """The column in a temperature unit ('' when none; one named for it first)."""
    kind: str = "damper_test"
    """What the entry in ``manifest`` is: ``damper_test`` or ``screen_run``."""
    rest_s: tuple[float, float] | None = None
    """A screen run's rest window [s] from its first sample (None: none at either end)."""


LEVEL_WORDS = ("current", "voltage", "volt", "level", "command", "coil", "strom", "corriente")
"""Words of a control level channel's name (a current or a voltage, commanded or measured)."""

FORCE_SYMBOLS = ("f",)
LEVEL_SYMBOLS = ("i", "y", "u")
"""A level channel's symbols (Dyke's NEES exports: ``Y``, the voltage to the damper)."""
DISPLACEMENT_SYMBOLS = ("d", "x")
"""Whole names that are a quantity's symbol (Dyke's NEES exports: ``D``, ``F``)."""


def _guess(
    columns: tuple[ColumnSummary, ...], words: tuple[str, ...], si: str, symbols: tuple[str, ...]
) -> str:
    """The column whose name holds one of ``words`` or is one of ``symbols``, one in unit
    ``si`` first."""
    named = [
        c
        for c in columns
        if not c.usable
        and (any(w in c.name.lower() for w in words) or split_unit(c.name)[0].lower() in symbols)
    ]
    named.sort(key=lambda c: c.si_unit != si)
    return named[0].name if named else ""


SHARE_MARGIN = 0.05
"""Least difference of dissipated shares (:func:`vscreen.pipeline.damper.dissipated_share`)
by which inspect prefers one of two displacement-like channels, a displacement and its
command, as the piston's [-] (a command 6 ms ahead at 9-12 Hz: 0.86-0.89 against 0.98)."""


def _work_share(raw, force: str, disp: str, fs: float) -> float:
    """:func:`vscreen.pipeline.damper.dissipated_share` of channel ``force`` along the
    velocity of channel ``disp``, as the file signs them [-] (1 for fewer than three
    samples where both are finite)."""
    both = np.isfinite(raw.columns[force]) & np.isfinite(raw.columns[disp])
    f, x = raw.columns[force][both], raw.columns[disp][both]
    return dissipated_share(f - f.mean(), np.gradient(x, 1 / fs)) if x.size > 2 else 1.0


def _by_signal(
    raw,
    cols: tuple[ColumnSummary, ...],
    force: str,
    disp: str,
    others: tuple[str, ...],
    fs: float,
) -> tuple[str, str, dict[str, str]]:
    """The force and displacement among the moving channels that no name identified (a
    logger's CHANNEL0 and CHANNEL1: which is which differs from file to file), by their
    :func:`roughness`; of two that move alike (a displacement and its command), the one
    whose velocity the force opposes most wholly, a command's being ahead of the
    piston's. With a note on each guess (keys ``force``, ``displacement``)."""
    taken = {force, disp, *others}
    rough = {
        c.name: r
        for c in cols
        if not c.usable and c.name not in taken and c.maximum > c.minimum
        for r in [roughness(raw.columns[c.name])]
        if math.isfinite(r)
    }
    ranked = sorted(rough, key=rough.get)
    notes: dict[str, str] = {}
    alike: list[str] = []
    if not disp and ranked:
        smooth = ranked[0]
        rest = [rough[c] for c in ranked[1:]] + ([roughness(raw.columns[force])] if force else [])
        if rest and min(rest) >= ROUGHER * rough[smooth]:
            disp = smooth
            notes["displacement"] = (
                f"guessed: the smoothest channel ({min(rest) / rough[smooth]:.0f}x): check"
            )
        elif len(ranked) > 2:
            alike = [c for c in ranked if rough[c] < ROUGHER * rough[smooth]]
    if not force and ranked and ranked[-1] != disp and ranked[-1] not in alike:
        top = ranked[-1]
        rest = [rough[c] for c in ranked[:-1]]
        rest += [roughness(raw.columns[disp])] if disp and disp not in rough else []
        if rest and rough[top] >= ROUGHER * max(rest):
            force = top
            notes["force"] = f"guessed: the roughest channel ({rough[top] / max(rest):.0f}x): check"
    if alike:
        # the file's force sign is not known yet: how wholly, either way
        shares = sorted((abs(_work_share(raw, force, c, fs)) if force else 0.0, c) for c in alike)
        best, second = shares[-1], shares[-2]
        if force and best[0] - second[0] >= SHARE_MARGIN:
            disp = best[1]
            notes["displacement"] = (
                f"guessed: of {' and '.join(alike)}, which move alike, the one whose velocity "
                f"the force opposes most ({best[0]:.2f} of its work, {second[0]:.2f}; the "
                "other a command ahead of it?): check"
            )
        else:
            notes["displacement"] = f"{' or '.join(alike)}: they move alike (one a command?)"
    return force, disp, notes


def _summary(raw, name: str) -> ColumnSummary:
    col = raw.columns[name]
    unit = raw.units.get(name, "")
    if not unit:
        si = "V" if raw.in_volts(name) else "file units"
    elif known_unit(unit):
        si = si_affine(unit)[0]
    else:
        si = unit
    finite = col[np.isfinite(col)]
    why = raw.why_unusable(name).split(" (known:")[0]
    return ColumnSummary(
        name=name,
        unit=unit,
        si_unit=si,
        minimum=float(finite.min()) if finite.size else math.nan,
        maximum=float(finite.max()) if finite.size else math.nan,
        missing=int(col.size - finite.size),
        usable=why,
    )


def _switches(col: np.ndarray, lo: float, hi: float) -> int:
    """How often a level channel switches between ``lo`` and ``hi``: crossings of a
    quarter and three quarters of the way, one after the other (noise on a level
    does not count)."""
    high = col > lo + 0.75 * (hi - lo)
    known = high | (col < lo + 0.25 * (hi - lo))
    return int(np.count_nonzero(np.diff(high[known])))


SINE_SHARE = 0.7
"""Least share of the motion's power within 15 % of its dominant frequency for inspect
to propose it as one steady sine (:func:`vscreen.model.signals.band_share`; a sine with
rest and ramps: 0.9 or more, Dyke's white noise: 0.1) [-]."""


M_PER_UNIT = 0.001
"""The displacement scale an entry proposes for a channel not in a length unit [m per
file unit] (the user sets the sensor's)."""

SINE_PERIODS = 4
"""Least periods of motion for inspect to propose a steady sine: ingest trims one at
each end and needs two steady ones between."""


def _level_lines(raw, name: str, fs: float) -> list[str]:
    """The manifest's segmentation by the level channel ``name``: its levels held for a
    second or more, or, where it switches faster, a level history."""
    col = raw.columns[name]
    col = col[np.isfinite(col)]
    unit = raw.units.get(name, "")
    amps = bool(unit) and known_unit(unit) and si_affine(unit)[0] == "A"
    control = "current_a" if amps else "voltage_v"
    key = "currents_a" if amps else "voltages_v"
    spans, short = segments_by_level(col, fs) if col.size else ([], [])
    head = [
        f'current_channel = "{name}"',
        f'control = "{control}"{" " * (16 - len(control))}'
        f"# {'amps' if amps else 'volts (or current_a, its levels in A)'}",
    ]
    if not spans and len(short) > 1:
        lo, hi = np.percentile(col, [1, 99])
        n = _switches(col, lo, hi)
        return [
            'segmentation = "level_history"  # the level switches '
            f"{n} time{'' if n == 1 else 's'} ({lo:.3g} to {hi:.3g}), never held for 1 s",
            *head,
        ]
    levels = ", ".join(f"{round(c, 2) + 0.0:g}" for _, _, c in spans) or "0.0"
    return [
        'segmentation = "current_channel"  # a segment per level held for 1 s or more',
        *head,
        f"{key} = [{levels}]  # as the channel shows them: set the nominal ones",
    ]


def _si(unit: str) -> str:
    """The SI unit a column's unit converts to ('' for none or one vscreen does not know)."""
    return si_affine(unit)[0] if unit and known_unit(unit) else ""


def _per(raw, name: str, sensor: str) -> str:
    """What a scale multiplies, and where to find it: the column's unit (a sensor's
    calibration for volts), or the file's own units."""
    unit = raw.units.get(name, "") or ("V" if raw.in_volts(name) else "")
    if unit == "V":
        return f"V: the {sensor}'s calibration"
    if unit:
        return unit
    hint = " (0.001 for mm, 0.01 for cm)" if sensor == "LVDT" else ""
    return f"file unit: the file gives none{hint}"


def _motion(raw, disp: str, fs: float) -> np.ndarray:
    """The displacement while it moves, in the file's longest DAQ segment (the whole
    file where it has none): rest left out, whose noise about the median would be taken
    for the motion's frequency."""
    spans = event_bounds(raw) or [(0, raw.time.size)]
    a, b = max(spans, key=lambda s: s[1] - s[0])
    x = raw.columns[disp][a:b]
    x = x[np.isfinite(x)]
    w = motion_window(x, fs)
    return x[w[0] : w[1]] if w else x


def _temperature(raw) -> str:
    """The column in a temperature unit, one whose name says so first ('' when none)."""
    found = [c for c in raw.columns if is_temperature_unit(raw.units.get(c, ""))]
    found.sort(key=lambda c: "temp" not in c.lower())
    return found[0] if found else ""


def _manifest(
    path: Path,
    raw,
    force: str,
    disp: str,
    fs: float,
    given: dict,
    level: str = "",
    temperature: str = "",
    notes: dict[str, str] | None = None,
) -> str:
    """A damper_test entry for the file, its nominal stroke and frequency estimated
    (``notes``: a comment on the force's and the displacement's line)."""
    notes = notes or {}
    named = {
        k: f'{k}_channel = "{v or "?"}"' for k, v in (("force", force), ("displacement", disp))
    }
    for k, note in notes.items():
        named[k] += " " * max(1, 33 - len(named[k])) + f"# {note}"
    lines = ["[[damper_test]]", f'name = "{path.stem}"', f'file = "{path.name}"', *named.values()]
    for k, v in given.items():
        if v:
            text = json.dumps(list(v)) if isinstance(v, tuple) else json.dumps(v)
            lines.append(f"{k} = {text}")
    si = {c: _si(raw.units.get(c, "")) for c in (force, disp) if c}
    if force and si[force] != "N":
        lines.append(f"force_scale = 1.0               # N per {_per(raw, force, 'load cell')}")
    if disp and si[disp] != "m":
        lines.append(f"displacement_scale = {M_PER_UNIT:g}      # m per {_per(raw, disp, 'LVDT')}")
    if force and disp:
        if _work_share(raw, force, disp, fs) < -2 * DISSIPATION_MIN:
            lines.append(
                "force_sign = -1                 # the file's force is along the piston's "
                "velocity; vscreen's is against it"
            )
    x = _motion(raw, disp, fs) if disp else np.empty(0)
    if x.size > 2 and np.ptp(x) > 0:
        # in mm: SI metres converted, a file's own units at the proposed scale
        scale = 1e3 if si[disp] == "m" else 1e3 * M_PER_UNIT
        with np.errstate(all="ignore"):
            freq = dominant_frequency(x, fs)
        share = band_share(x, fs, freq) if math.isfinite(freq) and freq > 0 else 0.0
        periods = x.size * freq / fs if share else 0.0
        if share >= SINE_SHARE and periods >= SINE_PERIODS:
            lines.append(
                f"amplitude_mm = {0.5 * scale * float(np.ptp(x)):.3g}"
                "          # half the peak-to-peak"
                + ("" if si[disp] == "m" else ", at the displacement_scale above")
                + " (with ramps it is less: check)"
            )
            lines.append(
                f"frequency_hz = {freq:.3g}"
                '          # or excitation = "sweep" / "random" without these two'
            )
        else:
            why = (
                f"{100 * share:.0f} % of the motion near {freq:.3g} Hz"
                if share < SINE_SHARE
                else f"{periods:.1f} periods of {freq:.3g} Hz, fewer than {SINE_PERIODS}"
            )
            lines.append(
                f'excitation = "random"           # not one steady sine: {why} '
                '("sweep" if swept; several sines: a schedule and cases)'
            )
    elif disp:
        lines.append(f"# {disp} does not move: is it the displacement?")
    if temperature:
        lines.append(
            f'temperature_channel = "{temperature}"  # its mean per level goes into the store'
        )
    if not (force and disp):
        lines.append(f"# name the force and displacement among: {', '.join(raw.columns)}")
        if raw.format == "logger_csv":
            lines.append("# logger channels are volts: force_scale [N/V], displacement_scale [m/V]")
    if level:
        lines += _level_lines(raw, level, fs)
    elif len(event_bounds(raw)) > 1:
        lines += _event_lines(raw, disp)
    else:
        lines += [
            'segmentation = "file"            # one level in this file; "events", "schedule",',
            '                                 # "current_channel" for several',
            'currents_a = [0.0]               # its level; or control = "voltage_v", voltages_v',
        ]
    return "\n".join(lines) + "\n"


STILL_SHARE = 0.05
"""A DAQ segment whose displacement's range (0.5th to 99.5th percentile: a test's rest
before and after its motion kept in, a spike left out) is below this share of the most
moving segment's does not move (a resume paused again at once) [-]."""


def _event_lines(raw, disp: str) -> list[str]:
    """The segmentation of a logger file cut by DAQ Pause/Resume: a level per segment,
    the segments' times listed; where one does not move (:data:`STILL_SHARE`), a
    schedule of the others (``events`` would give the still one a level too)."""
    spans = event_bounds(raw)
    t = raw.time - raw.time[0]
    moves = [True] * len(spans)
    if disp:
        x = raw.columns[disp]
        spread = [float(np.ptp(np.nanpercentile(x[a:b], [0.5, 99.5]))) for a, b in spans]
        moves = [s > STILL_SHARE * max(spread) for s in spread]
    windows = [(round(float(t[a]), 3), round(float(t[b - 1]), 3)) for a, b in spans]
    if all(moves):
        n = len(spans)
        return [
            'segmentation = "events"          # a level from each DAQ Resume to its Pause',
            f"currents_a = [{', '.join(['0.0'] * n)}]  # one per segment ({n}): set them",
            "# its segments [s from the first sample]: "
            + ", ".join(f"{a:g}-{b:g}" for a, b in windows),
        ]
    pairs = list(zip(windows, moves, strict=True))
    still = [f"{k + 1} ({a:g}-{b:g} s)" for k, ((a, b), m) in enumerate(pairs) if not m]
    kept = [list(w) for w, m in pairs if m]
    levels = ", ".join(["0.0"] * len(kept))
    return [
        'segmentation = "schedule"        # its DAQ segments by time, but for '
        f"{', '.join(still)}, in which the piston does not move",
        f"schedule_s = {json.dumps(kept)}",
        f"currents_a = [{levels}]  # one per window ({len(kept)}): set them",
    ]


REST_S = 0.4
"""Length of the rest window a screen run's entry proposes [s] (the twin's)."""
QUIET_SHARE = 0.02
"""A window is at rest where every channel's robust spread there is below this share of
its spread over the whole log (a running screen's: 1-2 g; its sensors' noise: a few mg,
0.2-0.5 % of it)."""
KINDS = ("auto", "damper_test", "screen_run")


def _sensor_channels(raw) -> list[str]:
    """The columns a screen run's accelerometers may use: a logger's channels (volts),
    else every usable column."""
    usable = [c for c in raw.columns if not raw.why_unusable(c)]
    return [c for c in usable if raw.in_volts(c)] or usable


def _rest_window(raw, names: list[str], fs: float) -> tuple[float, float] | None:
    """A window of :data:`REST_S` at the log's start, else at its end, in which every
    channel is at rest (:data:`QUIET_SHARE`), in seconds from the first sample."""
    n = int(round(REST_S * fs))
    if not names or raw.time.size < 4 * n:
        return None
    cols = [c[np.isfinite(c)] for c in (raw.columns[k] for k in names)]
    whole = [max(robust_std(c), 1e-12) for c in cols]
    t = raw.time - raw.time[0]
    lead = int(round(0.05 * fs))  # off the first and last samples: a logger's start
    for sl in (slice(lead, lead + n), slice(t.size - lead - n, t.size - lead)):
        if all(robust_std(c[sl]) < QUIET_SHARE * w for c, w in zip(cols, whole, strict=True)):
            return round(float(t[sl.start]), 3), round(float(t[sl.stop - 1]), 3)
    return None


def _screen_manifest(path: Path, raw, fs: float, names: list[str], rest, found: bool) -> str:
    """A screen_run entry for an accelerometer log whose sensors' channels are ``names``,
    and the accelerometer tables (``found``: recognised as one, not asked for)."""
    busiest = max(names, key=lambda c: robust_std(raw.columns[c][np.isfinite(raw.columns[c])]))
    x = raw.columns[busiest]
    x = x[np.isfinite(x)]
    x = x[x.size // 3 : 2 * x.size // 3]  # the nominal phase, not rest or run-down
    with np.errstate(all="ignore"):
        freq = dominant_frequency(x - x.mean(), fs)
    why = (
        f"{len(names)} channels in volts about a sensor's mid-supply, none named a force "
        "or a displacement (a bench record: --as damper_test)"
        if found
        else "as asked (--as screen_run)"
    )
    lines = [
        f"# a screen run: {why}",
        "[[screen_run]]",
        f'name = "{path.name.split(".")[0]}"',
        f'file = "{path.name}"',
    ]
    if rest is None:
        lines.append(
            "# no rest at the log's start or end: give each sensor's zero_g_v, or a rest_s"
        )
    else:
        begun = rest[0] > 0.5 * float(np.ptp(raw.time))
        note = (
            "at rest after the run-down: the log begins with the screen running"
            if begun
            else "at rest before the start-up"
        )
        lines.append(f"rest_s = [{rest[0]:g}, {rest[1]:g}]  # {note}")
    lines += [
        "# motor_on_s, motor_off_s: optional, the nominal phase is found without them",
        (
            f"# the exciter runs at about {freq:.4g} Hz ({busiest}, the log's middle third)"
            if math.isfinite(freq)
            else None
        ),
        "",
        "# one table per sensor, for the whole campaign: which channel is its X and its Y",
        f"# (among {', '.join(names)}), its model and where it sits on the riddle",
        "[[accelerometer]]",
        'id = "S1"',
        'model = "ADXL325"               # or ADXL326; or sensitivity_v_per_g',
        "supply_v = 3.0",
        "position_m = [0.0, 0.0]         # (l, h) on the riddle [m]: set it",
        "mount_angle_deg = 18.0          # the side wall's inclination: set it",
        f'channel_x = "{names[0]}"',
        f'channel_y = "{names[1] if len(names) > 1 else "?"}"',
    ]
    return "\n".join(line for line in lines if line is not None) + "\n"


def _looks_like_screen(raw, channels: list[str], force: str, disp: str) -> bool:
    """A logger's log of four or more ``channels`` (:func:`_sensor_channels`), none named
    a force or a displacement, each about the mid-supply level of a ratiometric sensor
    (0.3-3.3 V): accelerometers. A bench record has two or three, or a load cell about
    0 V and an LVDT's offset."""
    if raw.format != "logger_csv" or force or disp or len(channels) < 4:
        return False
    return all(0.3 < np.nanmedian(raw.columns[c]) < 3.3 for c in channels)


def inspect_file(
    path: str | Path,
    fmt: str = "auto",
    columns: tuple[str, ...] = (),
    sheet: str | None = None,
    time_column: str | None = None,
    sample_rate_hz: float | None = None,
    kind: str = "auto",
) -> FileInspection:
    """Read one raw file as ingest does and describe it (see the module docstring).

    ``kind``: the entry to propose, ``damper_test`` or ``screen_run``; ``auto``: a
    screen run for an accelerometer log (:func:`_looks_like_screen`).

    Raises
    ------
    RawFormatError
        Where ingest would refuse the file, with the same one-line message.
    """
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    path = Path(path)
    raw = read_raw(path, fmt, columns, None, sample_rate_hz, time_column, sheet)
    t = raw.time
    fs = (t.size - 1) / float(t[-1] - t[0])
    cols = tuple(_summary(raw, n) for n in raw.columns)
    force = _guess(cols, FORCE_WORDS, "N", FORCE_SYMBOLS)
    disp = _guess(cols, DISPLACEMENT_WORDS, "m", DISPLACEMENT_SYMBOLS)
    level = _guess(cols, LEVEL_WORDS, "A", LEVEL_SYMBOLS)
    level = "" if level in (force, disp) else level
    temperature = _temperature(raw)
    channels = _sensor_channels(raw)
    screen = kind == "screen_run" or (
        kind == "auto" and _looks_like_screen(raw, channels, force, disp)
    )
    notes: dict[str, str] = {}
    if not screen:
        force, disp, notes = _by_signal(raw, cols, force, disp, (level, temperature), fs)
    rest = _rest_window(raw, channels, fs) if screen else None
    given = {
        "columns": columns,
        "sheet": sheet,
        "time_column": time_column,
        "sample_rate_hz": sample_rate_hz,
    }
    return FileInspection(
        file=str(path),
        format=raw.format,
        samples=int(t.size),
        sample_rate_hz=float(fs),
        duration_s=float(t[-1] - t[0]),
        started=raw.header.get("Started", ""),
        header={k: v for k, v in raw.header.items() if k != "Started"},
        events=len(raw.events),
        columns=cols,
        force_channel="" if screen else force,
        displacement_channel="" if screen else disp,
        warnings=tuple(raw.warnings),
        manifest=(
            _screen_manifest(path, raw, fs, channels, rest, kind == "auto")
            if screen
            else _manifest(path, raw, force, disp, fs, given, level, temperature, notes)
        ),
        temperature_channel=temperature,
        kind="screen_run" if screen else "damper_test",
        rest_s=rest,
    )
