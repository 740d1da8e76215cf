"""Readers for raw logger and test-machine files, with the checks a raw file needs.

Five formats (``docs/formats.md``); the three text ones are also read from ``.gz``
transparently:

``logger_csv``
    A data logger's CSV export: ``Key: value`` header lines (``Header Size``,
    ``Sampling Interval``, ``Sample Count``, ...), one line of column names
    (``Sample Number, Date/Time, CHANNEL0, ..., Events``), then rows.
``csv``
    Plain CSV: one line of column names, units in brackets or parentheses
    (``time [s]``, ``acc (V)``), numeric rows.
``mts_text``
    A test machine's text export: optional preamble lines, tab-, comma- or
    semicolon-separated columns with unit-annotated names (``Time (s)``,
    ``Displacement (mm)``, ``Force (kN)``).
``xlsx``
    An Excel workbook's sheet (the first, or the manifest's ``sheet``), read as a
    ``csv`` table whose lines are its rows; date and time cells as time stamps.
``mat``
    A MATLAB MAT-file (v4-v7 through scipy, v7.3 through h5py): its numeric
    vectors of one length are the columns, named by their variables (a struct's
    fields as ``s.field``), time from a vector ``t`` or ``time`` [s] or the
    manifest's sample rate; or one matrix whose columns the caller names
    (``columns``, and ``matrix`` when the file holds several). Messages give the
    1-based sample number as the line.

A ``csv`` or ``mts_text`` file without a line of column names (MATLAB's
``save -ascii``, ``dlmwrite``: numbers only, also space-separated) is read
when the caller names its columns (``columns``, from the manifest).

Units in column names are parsed and converted to SI here, at the edge:
every :class:`RawTable` column is in SI (or volts), and ``units`` records what
the file said. Raw files are opened read-only and never modified.
"""

from __future__ import annotations

import codecs
import dataclasses as dc
import gzip
import io
import math
import re
import tempfile
import zipfile
import zlib
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
from scipy.optimize import minimize_scalar

from vscreen.model.errors import VscreenError, quote, quote_list

__all__ = [
    "RawFormatError",
    "RawTable",
    "TEMPERATURE_UNIT",
    "check_clipping",
    "column_key",
    "column_unit",
    "is_temperature_unit",
    "known_unit",
    "read_raw",
    "repair_bad_samples",
    "si_affine",
    "si_factor",
]


class RawFormatError(VscreenError, ValueError):
    """A raw file cannot be read as it claims; the message names file and line."""


# unit -> (SI unit, factor)
_UNITS = {
    "s": ("s", 1.0),
    "sec": ("s", 1.0),
    "ms": ("s", 1e-3),
    "min": ("s", 60.0),
    "m": ("m", 1.0),
    "mm": ("m", 1e-3),
    "um": ("m", 1e-6),
    "µm": ("m", 1e-6),
    "cm": ("m", 1e-2),
    "in": ("m", 0.0254),
    "inch": ("m", 0.0254),
    "n": ("N", 1.0),
    "kn": ("N", 1e3),
    "lbf": ("N", 4.4482216152605),
    # a dyno's (Roehrig's) and a US test machine's force: pound-force
    "lb": ("N", 4.4482216152605),
    "lbs": ("N", 4.4482216152605),
    "kip": ("N", 4448.2216152605),
    "dan": ("N", 10.0),  # decanewton, on European test machines
    "kgf": ("N", 9.80665),
    "v": ("V", 1.0),
    "mv": ("V", 1e-3),
    "a": ("A", 1.0),
    "ma": ("A", 1e-3),
    "m/s^2": ("m/s^2", 1.0),
    "m/s2": ("m/s^2", 1.0),
    "g": ("m/s^2", 9.80665),
    "m/s": ("m/s", 1.0),
    "mm/s": ("m/s", 1e-3),
    "cm/s": ("m/s", 1e-2),
    "in/s": ("m/s", 0.0254),
    "in/sec": ("m/s", 0.0254),
    "mm/sec": ("m/s", 1e-3),
    "m/sec": ("m/s", 1.0),
    "hz": ("Hz", 1.0),
}
TEMPERATURE_UNIT = "degC"
"""The unit temperatures are kept in: a rig's oil or coil temperature is read and
reported in degrees Celsius, the unit its users read."""
# unit -> (factor, offset) to degrees Celsius; "C" on a damper rig is a temperature
_TEMPERATURES = {
    **dict.fromkeys(("c", "°c", "ºc", "degc", "deg.c", "celsius", "℃"), (1.0, 0.0)),
    **dict.fromkeys(("f", "°f", "ºf", "degf", "deg.f", "fahrenheit", "℉"), (5 / 9, -160 / 9)),
    **dict.fromkeys(("k", "kelvin"), (1.0, -273.15)),
}
_UNIT_IN_NAME = re.compile(r"^\s*(.*?)\s*[\[(]\s*([^\])]+?)\s*[\])]\s*$")


def si_factor(unit: str, where: str = "") -> tuple[str, float]:
    """SI unit and multiplier for a unit string from a file header.

    Raises
    ------
    RawFormatError
        For a unit vscreen does not know (rather than assuming one).
    """
    key = _unit_key(unit)
    if key not in _UNITS:
        known = ", ".join(sorted(_UNITS)) + "; temperatures " + ", ".join(sorted(_TEMPERATURES))
        raise RawFormatError(f"{where}unknown unit {quote(unit)} (known: {known})")
    return _UNITS[key]


def _unit_key(unit: str) -> str:
    return unit.strip().lower().replace(" ", "").replace("²", "^2")


def si_affine(unit: str, where: str = "") -> tuple[str, float, float]:
    """Unit, multiplier and offset that convert a column in ``unit`` to vscreen's:
    ``value * factor + offset``. SI (:func:`si_factor`, offset 0), except
    temperatures, which go to :data:`TEMPERATURE_UNIT` (°F and K with an offset).

    Raises
    ------
    RawFormatError
        For a unit vscreen does not know.
    """
    key = _unit_key(unit)
    if key in _TEMPERATURES:
        return (TEMPERATURE_UNIT, *_TEMPERATURES[key])
    return (*si_factor(unit, where), 0.0)


def is_temperature_unit(unit: str) -> bool:
    """True for a unit :func:`si_affine` converts to :data:`TEMPERATURE_UNIT`."""
    return _unit_key(unit) in _TEMPERATURES


def known_unit(unit: str) -> bool:
    """True for no unit or one :func:`si_affine` converts."""
    return not unit or _unit_key(unit) in _UNITS or is_temperature_unit(unit)


def split_unit(name: str) -> tuple[str, str]:
    """``'Force (kN)'`` -> ``('Force', 'kN')``; no unit -> ``(name, '')``."""
    m = _UNIT_IN_NAME.match(name)
    return (m.group(1).strip(), m.group(2).strip()) if m else (name.strip(), "")


@dataclass(frozen=True)
class RawTable:
    """Columns of one raw file, numeric, in SI units (or V; temperatures in °C).

    Attributes
    ----------
    path, format : where it came from and how it was read
    columns : name -> float64 array (names without their unit)
    units : name -> unit as written in the file ('' when none)
    header : header key -> value (logger_csv) or preamble lines
    events : (row index, text) of logger events such as 'DAQ Pause'
    time : sample times [s] (from a time column, time stamps or the sample interval)
    first_data_line : file line number (1-based) of the first row, for messages
    warnings : what was repaired or is suspicious, for the store
    """

    path: Path
    format: str
    columns: dict[str, np.ndarray]
    units: dict[str, str]
    header: dict[str, str]
    events: list[tuple[int, str]]
    time: np.ndarray
    first_data_line: int
    warnings: list[str] = field(default_factory=list)
    unusable: dict[str, str] = field(default_factory=dict)
    """Columns no channel may use, kept as read: a unit vscreen does not know (a
    pressure; left in file units) or text cells (a notes column; NaN there): name ->
    the error that using one raises."""

    def line(self, row: int) -> int:
        """1-based line number in the file of data row ``row``."""
        return self.first_data_line + row

    def rows(self, a: int, b: int) -> str:
        """Data rows ``a`` to ``b - 1`` in the file's terms: ``lines 8-1860`` of a text
        file, ``samples 1-10001`` of a MAT-file."""
        word = "samples" if self.format == "mat" else "lines"
        return f"{word} {self.line(a)}-{self.line(b - 1)}"

    def in_volts(self, name: str) -> bool:
        """A logger export's channel (``CHANNELk``): volts, though no unit is written."""
        return self.format == "logger_csv" and name.upper().startswith("CH")

    def why_unusable(self, name: str) -> str:
        """Why no channel may use column ``name`` (the error, less the file), else ''."""
        return self.unusable.get(name, "").removeprefix(f"{self.path}: ")


def _raw_bytes(path: Path):
    return gzip.open(path, "rb") if path.suffix == ".gz" else open(path, "rb")


def _encoding(path: Path) -> str:
    """How a text file is encoded: UTF-8 (with or without Excel's byte-order mark),
    UTF-16 (Windows' "Unicode" text, with its mark), else Windows-1252 (a rig's
    `µm` or `°C` written by an older Windows program)."""
    with _raw_bytes(path) as fh:
        head = fh.read(1 << 16)
    if head.startswith(codecs.BOM_UTF8):
        return "utf-8-sig"
    if head.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        return "utf-16"
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as exc:
        if exc.start < len(head) - 4:  # not just a character cut at the 64 KiB mark
            return "cp1252"
    return "utf-8"


def _open_text(path: Path):
    # read-only, never modified; undecodable bytes become U+FFFD, never an exception
    return io.TextIOWrapper(_raw_bytes(path), encoding=_encoding(path), errors="replace")


def _last_line_truncated(path: Path) -> bool:
    """True when the file does not end with a newline (an interrupted write)."""
    utf16 = _encoding(path) == "utf-16"
    with _raw_bytes(path) as fh:
        if path.suffix == ".gz":
            tail = b""
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                tail = (tail + chunk)[-2:]
        else:
            fh.seek(0, 2)
            size = fh.tell()
            fh.seek(max(size - 2, 0))
            tail = fh.read()
    if not tail:
        return False
    if utf16:
        return tail not in (b"\n\x00", b"\x00\n")
    return tail[-1:] != b"\n"


def _sniff_delimiter(line: str) -> str:
    for d in ("\t", ";", ","):
        if d in line:
            return d
    return r"\s+"


def _read_numeric(
    path: Path,
    skip: int,
    names: list[str],
    sep: str,
    numeric: list[str],
    where: str,
    decimal: str = ".",
    stamps: tuple[str, ...] = (),
    text_ok: bool = False,
) -> tuple[dict, list[tuple[int, str]], dict, dict]:
    """Read the data rows with pandas' C parser in chunks; on a bad value, find its line.

    Returns the numeric columns as float64 arrays, the non-empty ``Events``
    cells as (row, text), the ``stamps`` columns (time stamps) as strings and,
    with ``text_ok``, the columns holding text (:func:`_read_with_text`) instead
    of an error. Chunks keep the peak memory near one copy of the data.
    """
    parts: dict[str, list[np.ndarray]] = {n: [] for n in (*numeric, *stamps)}
    events: list[tuple[int, str]] = []
    row0 = 0
    try:
        with _open_text(path) as fh:
            reader = _csv(
                fh,
                sep,
                skip,
                names,
                dtype={n: np.float64 if n in numeric else str for n in names},
                na_values=["nan", "NaN", ""],
                decimal=decimal,
                chunksize=1 << 19,
            )
            for chunk in reader:
                for n in numeric:
                    parts[n].append(chunk[n].to_numpy(dtype=np.float64))
                for n in stamps:
                    parts[n].append(chunk[n].to_numpy(dtype=str))
                if "Events" in chunk:
                    ev = chunk["Events"]
                    for r in np.flatnonzero(ev.notna().to_numpy()):
                        text = str(ev.iloc[r]).strip()
                        if text:
                            events.append((row0 + int(r), text))
                row0 += len(chunk)
    except ValueError as exc:
        if not text_ok or isinstance(exc, pd.errors.ParserError):
            raise _bad_value(path, skip, names, sep, numeric, decimal, where, exc) from None
        return _read_with_text(path, skip, names, sep, numeric, decimal, stamps, where)
    cols = {n: np.concatenate(parts.pop(n)) if row0 else np.empty(0) for n in numeric}
    texts = {n: np.concatenate(parts.pop(n)) if row0 else np.empty(0, str) for n in stamps}
    return cols, events, texts, {}


def _csv(fh, sep: str, skip: int, names: list[str], **kw):
    """pandas' C parser on the data rows of a text table, every field named."""
    # no usecols: with it pandas drops a row's extra fields silently
    return pd.read_csv(
        fh,
        sep=sep,
        skiprows=skip,
        header=None,
        names=names,
        skipinitialspace=True,
        engine="c",
        keep_default_na=False,
        on_bad_lines="error",
        **kw,
    )


UNREADABLE = "unreadable data rows"
"""What a bad row is called where no line and column can be named."""


def _bad_value(path, skip, names, sep, numeric, decimal, where, exc) -> RawFormatError:
    """The error for rows pandas could not read, naming the first bad line and column."""
    found = _locate_bad_value(path, skip, names, sep, numeric, decimal)
    if found == UNREADABLE:  # the reader's own words are then all there is
        said = str(exc).strip().splitlines()
        found += f" ({quote(said[0], 80) if said else type(exc).__name__})"
    return RawFormatError(f"{where}{found}")


def _read_with_text(path, skip, names, sep, numeric, decimal, stamps, where):
    """:func:`_read_numeric` for a table with text in some column (a notes column):
    every cell read as text, then as a number where it is one. Returns also, per
    column holding text, the row and text of its first such cell."""
    try:
        with _open_text(path) as fh:
            table = _csv(fh, sep, skip, names, dtype=str)
    except ValueError as exc:  # pandas' ParserError is a ValueError
        raise _bad_value(path, skip, names, sep, numeric, decimal, where, exc) from None
    cols, texty = {}, {}
    for n in numeric:
        cells = table[n].fillna("").str.strip()
        if decimal == ",":
            cells = cells.str.replace(",", ".", regex=False)
        values = pd.to_numeric(cells, errors="coerce")
        text = (values.isna() & ~cells.isin(["", "nan", "NaN"])).to_numpy()
        if text.any():
            r = int(np.argmax(text))
            texty[n] = (r, str(table[n].iloc[r]))
        cols[n] = np.array(values, dtype=np.float64)  # a writable copy
    texts = {n: table[n].fillna("").to_numpy(dtype=str) for n in stamps}
    return cols, [], texts, texty


def _locate_bad_value(
    path: Path, skip: int, names: list[str], sep: str, numeric: list[str], decimal: str
) -> str:
    idx = [names.index(n) for n in numeric]
    splitter = re.compile(sep) if sep == r"\s+" else None
    with _open_text(path) as fh:
        for lineno, line in enumerate(fh, start=1):
            if lineno <= skip or not line.strip():
                continue
            parts = splitter.split(line.strip()) if splitter else line.rstrip("\r\n").split(sep)
            if len(parts) > len(names):
                return f"line {lineno}: {len(parts)} fields, the header names {len(names)}"
            for i in idx:
                if i >= len(parts):
                    return f"line {lineno}: missing field {names[i]!r}"
                text = parts[i].strip()
                if text in ("", "nan", "NaN"):
                    continue
                try:
                    float(text.replace(",", ".") if decimal == "," else text)
                except ValueError:
                    return f"line {lineno}: {names[i]!r} is not a number: {quote(text, 16)}"
    return UNREADABLE


def _finish(
    path, fmt, cols, units, header, events, time, first_line, where, warnings, truncated, texty=None
):
    n = len(time)
    if truncated and n:
        # An interrupted write leaves a partial last line that parses as a
        # shorter number ("2." for "2.3491") or a NaN: never trust it.
        warnings.append(
            f"{path.name}: line {first_line + n - 1} has no line end (truncated "
            "write); that last row was dropped"
        )
        cols = {k: v[:-1] for k, v in cols.items()}
        time = time[:-1]
        events = [(r, t) for r, t in events if r < n - 1]
        n -= 1
    if n < 2:
        raise RawFormatError(f"{where}fewer than two data rows")
    unusable = dict(texty or {})
    for name, col in cols.items():
        unit = units.get(name, "")
        if unit:
            try:
                _, factor, offset = si_affine(unit, where=f"{where}column {name!r}: ")
            except RawFormatError as exc:
                # a rig logs more than force and displacement (a pressure, a strain):
                # refuse the unit only where a channel uses it
                unusable.setdefault(name, str(exc))
                continue
            col *= factor
            col += offset
    return RawTable(
        path=path,
        format=fmt,
        columns=cols,
        units=units,
        header=header,
        events=events,
        time=np.asarray(time, dtype=np.float64),
        first_data_line=first_line,
        warnings=warnings,
        unusable=unusable,
    )


TIME_NAMES = ("t", "time", "tout")
"""Names of a MAT-file's time vector (any case; ``tout``: Simulink's)."""

TABLE_TIME_NAMES = TIME_NAMES + (
    "timestamp",
    "time stamp",
    "date/time",
    "datetime",
    "date time",
    "elapsed time",
    "time_s",
    "x_value",
    "tiempo",
    "zeit",
    "temps",
)
"""Names a text table's time column goes by (any case; `time_column` names any other);
``X_Value`` is LabVIEW's, in its ``.lvm`` text files."""


def _names_units(raw: list[str], where: str, line: int | None) -> tuple[list[str], dict]:
    """Column names without their units, and the units (``'Force (kN)'`` -> ``Force``,
    ``kN``). A file's name given in several units (a rig's ``Force (V)`` beside its
    ``Force (N)``) keeps each unit in its name; a name twice otherwise is an error
    (``line`` of the names, None: the manifest's)."""
    split = [split_unit(rn) for rn in raw]
    bases = [b for b, _ in split]
    names, units = [], {}
    for base, unit in split:
        name = base
        if bases.count(base) > 1 and unit and line is not None:
            name = f"{base} ({unit})"  # the manifest's own columns can be named apart
        if name in names:
            at = "the manifest's columns name" if line is None else f"line {line}: column"
            raise RawFormatError(f"{where}{at} {quote(name)} twice")
        names.append(name)
        units[name] = unit
    return names, units


def _matches(keys, units: dict, name: str) -> list[str]:
    """The columns a manifest's ``name`` may mean: that key; else, ``name`` with a
    unit, the first column of its name in that unit; else, without one, every column
    of that name whatever its unit (``Force (V)`` and ``Force (N)``)."""
    if name in keys:
        return [name]
    base, unit = split_unit(name)
    if unit:
        same = (k for k in keys if split_unit(k)[0] == base)
        return [k for k in same if units.get(k, "").lower() == unit.lower()][:1]
    return [k for k in keys if split_unit(k)[0] == name]


def column_key(table: RawTable, name: str) -> str | None:
    """The key in ``table.columns`` of the channel a manifest calls ``name``.

    ``name`` as the file writes it with or without its unit (``Force`` or ``Force
    (N)``); None when there is none.

    Raises
    ------
    RawFormatError
        Where ``name`` matches several columns (``Force`` of a file with ``Force (V)``
        and ``Force (N)``), or its column has a unit vscreen does not know.
    """
    found = _matches(table.columns, table.units, name)
    if len(found) > 1:
        raise RawFormatError(
            f"{table.path}: channel {quote(name)} is in the file in several units "
            f"({quote_list(found)}): name one of them"
        )
    key = found[0] if found else None
    if key in table.unusable:
        raise RawFormatError(table.unusable[key])
    return key


def _bare_time(path: Path, tcol: str, units: dict, what: str, warnings: list[str]) -> None:
    # many rigs write a bare "time"; seconds is what they mean, and a wrong guess
    # shows against the manifest's sample_rate_hz
    if not units.get(tcol):
        warnings.append(f"{path.name}: time {what} {tcol!r} has no unit: read as seconds")


def _time_from(table: RawTable, tcol: str) -> RawTable:
    """``table`` with its column ``tcol`` (converted to seconds) as its time base."""
    if tcol in table.unusable:
        raise RawFormatError(table.unusable[tcol])
    cols = dict(table.columns)
    time = cols.pop(tcol)
    units = {k: v for k, v in table.units.items() if k != tcol}
    return dc.replace(table, columns=cols, units=units, time=time)


LOGGER_TIME_FORMATS = (
    "%m/%d/%Y %I:%M:%S.%f %p",
    "%m/%d/%Y %I:%M:%S %p",
    "%Y-%m-%d %H:%M:%S.%f",
    "%m/%d/%Y %H:%M:%S",
    "%m/%d/%Y %H:%M",
)
"""How loggers write ``Date/Time`` (the UTFSM export: ``05/13/2022 05:00:29.714 PM``;
Excel, saving the export again: ``5/13/2022 17:00``)."""


def _logger_start(names: list[str], row: str, sep: str = ",") -> str:
    """ISO date and time of a logger export's first row, '' when it has none we can read.

    Only informative (which records were taken in one session), so an odd
    format is not an error."""
    k = names.index("Date/Time") if "Date/Time" in names else -1
    cells = row.split(sep)
    if not 0 <= k < len(cells):
        return ""
    text = cells[k].strip()
    for fmt in LOGGER_TIME_FORMATS:
        try:
            return datetime.strptime(text, fmt).isoformat(timespec="seconds")
        except ValueError:
            continue
    return ""


def _header_value(text: str) -> str:
    """A logger header line's value, without the empty cells a spreadsheet adds when it
    saves the export again (``Header Size:  7,,,,``)."""
    return text.strip().rstrip(",;\t").strip()


def _read_logger_csv(path: Path, where: str) -> RawTable:
    header: dict[str, str] = {}
    with _open_text(path) as fh:
        lines = [fh.readline() for _ in range(64)]
    size = None
    for line in lines:
        key, sep, value = line.partition(":")
        if key.strip().lower() == "header size" and sep:
            size = _header_value(value)
            break
    if size is None:
        raise RawFormatError(
            f"{where}no 'Header Size:' line in the first lines (not a logger CSV export?)"
        )
    if not size.isdigit() or not 1 <= int(size) <= len(lines):
        raise RawFormatError(
            f"{where}'Header Size: {quote(size, 16)[1:-1]}' is not a line count of the header"
            f" (a whole number, at most {len(lines)})"
        )
    size = int(size)
    if not lines[size - 1].strip():
        raise RawFormatError(
            f"{where}'Header Size: {size}' is larger than the header (line {size} is empty)"
        )
    # 'Header Size' counts the header lines including the column names (the last).
    for line in lines[: size - 1]:
        key, sep, value = line.partition(":")
        if sep:
            header[key.strip()] = _header_value(value)
    # saved again by a spreadsheet in a European locale: ';' between cells, ',' decimals
    first = lines[size] if size < len(lines) else ""
    sep = ";" if lines[size - 1].count(";") > lines[size - 1].count(",") else ","
    decimal = "," if sep == ";" and re.search(r"\d,\d", first) else "."
    names = [n.strip() for n in lines[size - 1].split(sep)]
    started = _logger_start(names, first, sep)
    if started:
        header["Started"] = started
    if not names or names[0].lower() != "sample number":
        raise RawFormatError(
            f"{where}line {size}: expected the column names "
            f"'Sample Number, ...', got {quote(lines[size - 1].strip())}"
        )
    numeric = [n for n in names if n not in ("Date/Time", "Events")]
    cols, events, _, _ = _read_numeric(path, size, names, sep, numeric, where, decimal)
    if decimal == ",":
        header = {k: v.replace(",", ".") for k, v in header.items()}
    try:
        interval = float(header["Sampling Interval"])
    except (KeyError, ValueError):
        raise RawFormatError(f"{where}header has no valid 'Sampling Interval'") from None
    first = size + 1
    warnings: list[str] = []
    sn = cols.pop("Sample Number")  # becomes the time base, not a channel
    if sn.size < 2:
        raise RawFormatError(f"{where}fewer than two data rows after the header")
    _check_increasing(sn, "sample number", where, first)
    steps = np.diff(sn)
    if np.any(steps != 1):
        r = int(np.argmax(steps != 1)) + 1
        warnings.append(
            f"{path.name}: line {first + r}: {int(steps[r - 1]) - 1} samples "
            "missing (sample-number gap); time follows the sample numbers"
        )
    count = header.get("Sample Count")
    truncated = _last_line_truncated(path)
    if count and count.strip().isdigit() and int(count) != sn.size - int(truncated):
        warnings.append(
            f"{path.name}: header says Sample Count {count}, the file has "
            f"{sn.size - int(truncated)} rows"
        )
    if not math.isfinite(interval) or interval <= 0:
        raise RawFormatError(f"{where}header 'Sampling Interval' must be > 0 s")
    rate = header.get("Sampling Rate")
    if rate is not None:
        try:
            rate_hz = float(rate)
        except ValueError:
            raise RawFormatError(
                f"{where}header 'Sampling Rate' is not a number: {quote(rate, 16)}"
            ) from None
        if abs(rate_hz * interval - 1.0) > 1e-3:
            raise RawFormatError(
                f"{where}header Sampling Rate {rate_hz:g} Hz disagrees with its Sampling "
                f"Interval {interval:g} s ({1 / interval:g} Hz)"
            )
    time = (sn - sn[0]) * interval
    return _finish(
        path, "logger_csv", cols, {}, header, events, time, first, where, warnings, truncated
    )


def _split(line: str, sep: str) -> list[str]:
    """The fields of one line (quotes and surrounding blanks removed)."""
    parts = re.split(sep, line.strip()) if sep == r"\s+" else line.rstrip("\r\n").split(sep)
    return [c.strip().strip('"') for c in parts]


_DATE_CELL = re.compile(r"^\d{1,4}[-/.]\d{1,2}[-/.]\d{1,4}(T[\d:.,]+(Z|[+-]\d{2}:?\d{2})?)?$")
_CLOCK_CELL = re.compile(r"^\d{1,2}:\d{2}(:\d{2}([.,]\d+)?)?$")
_STAMP = re.compile(
    r"^(\d{1,4}[-/.]\d{1,2}[-/.]\d{1,4}([ T]\d{1,2}:\d{2}(:\d{2}([.,]\d+)?)?)?"
    r"|\d{1,2}:\d{2}(:\d{2}([.,]\d+)?)?)(\s*[AaPp][Mm])?(Z|[+-]\d{2}:?\d{2})?$"
)
"""A time stamp cell: a date, a date and time of day, or a time of day."""

STAMP_FORMATS = (
    *LOGGER_TIME_FORMATS[:2],  # a US logger's, AM/PM
    "%m/%d/%Y %H:%M:%S.%f",
    "%m/%d/%Y %H:%M:%S",
    "%d/%m/%Y %H:%M:%S.%f",
    "%d/%m/%Y %H:%M:%S",
    "%d.%m.%Y %H:%M:%S.%f",
    "%d.%m.%Y %H:%M:%S",
    "%Y/%m/%d %H:%M:%S.%f",
    "%Y/%m/%d %H:%M:%S",
    "%H:%M:%S.%f",
    "%H:%M:%S",
)
"""Time stamps other than ISO 8601 (``2025-11-14 19:15:18.706515``, read as such)
that a time column may hold; the first that reads the first and last stamp wins."""


def _data_cell(text: str) -> bool:
    """A cell of a data line, as the head scan splits it: a number, date or clock time."""
    return _is_number(text) or bool(
        _DATE_CELL.match(text) or _CLOCK_CELL.match(text) or text.lower() in ("am", "pm")
    )


def _stamp_seconds(stamps: np.ndarray, name: str, where: str, first: int) -> tuple[np.ndarray, str]:
    """Seconds since the first stamp of a column of time stamps, and that stamp in ISO."""
    values = pd.Series(stamps).str.strip().str.replace(",", ".", regex=False)
    iso = bool(re.match(r"^\d{4}-\d{2}-\d{2}", values.iloc[0]))
    fmt = "ISO8601" if iso else None
    for f in () if iso else STAMP_FORMATS:
        try:
            datetime.strptime(values.iloc[0], f)
            datetime.strptime(values.iloc[-1], f)
        except ValueError:
            continue
        fmt = f
        break
    if fmt is None:
        raise RawFormatError(
            f"{where}line {first}: time stamp {quote(str(stamps[0]), 32)} of column {quote(name)} "
            "in a form vscreen does not read (ISO 8601 or e.g. '05/13/2022 05:00:29.714 PM');"
            " give sample_rate_hz and time_column another column, or convert it to seconds"
        )
    ts = pd.to_datetime(values, format=fmt, errors="coerce")
    bad = ts.isna().to_numpy()
    if bad.any():
        r = int(np.argmax(bad))
        like = f"like the first one ({quote(str(stamps[0]), 32)})" if r else "as a date and time"
        raise RawFormatError(
            f"{where}line {first + r}: time stamp {quote(str(stamps[r]), 32)} of column "
            f"{quote(name)} does not read {like}"
        )
    ns = ts.to_numpy(dtype="datetime64[ns]") if ts.dt.tz is None else ts.dt.tz_convert(None)
    ns = np.asarray(ns, dtype="datetime64[ns]").astype(np.int64)
    sec = (ns - ns[0]) * 1e-9
    if fmt.startswith("%H"):  # a time of day alone: past midnight the clock starts again
        sec += 86400.0 * np.cumsum(np.diff(sec, prepend=sec[0]) < -43200.0)
        return sec, ""
    return sec, ts.iloc[0].isoformat(timespec="seconds")


HEAD_LINES = 256
"""Lines a text table's preamble, names and units may take before its first row of
numbers (a catman or DEWESoft export describes each channel in a few lines)."""


def _read_table(
    path: Path,
    fmt: str,
    where: str,
    columns: tuple[str, ...] = (),
    time_column: str | None = None,
    rate: float | None = None,
) -> RawTable:
    """Plain CSV and MTS-style text: find the names line (or take ``columns`` for a file
    without one), then numbers; time from a time column, a column of time stamps
    or ``rate``."""
    with _open_text(path) as fh:
        head = [fh.readline() for _ in range(HEAD_LINES)]
    names_line = data_line = None
    for i, line in enumerate(head):
        if not line.strip():
            continue
        cells = [c.strip().strip('"') for c in re.split(r"[\t;,\s]+", line.strip())]
        if all(_data_cell(c) for c in cells if c):
            data_line = i
            break
        names_line = i
    # the first rows may carry a note ("0.01,5.2,3,start"): rows of mostly numbers with
    # the data's field count are data, and the names lie above them
    while not columns and names_line is not None and data_line is not None:
        sep = _sniff_delimiter(head[data_line])
        row = _split(head[names_line], sep)
        numbers = sum(_is_number(c.replace(",", ".") if sep != "," else c) for c in row)
        if len(row) != len(_split(head[data_line], sep)) or 2 * numbers <= len(row):
            break
        data_line = names_line
        names_line = next((i for i in range(names_line - 1, -1, -1) if head[i].strip()), None)
    if columns:
        if data_line is None:
            raise RawFormatError(f"{where}no line of numbers in the first {len(head)} lines")
        if names_line is not None and names_line == data_line - 1:
            # a line of names right above the numbers: the file names its own columns
            raise RawFormatError(
                f"{where}line {names_line + 1} names the columns "
                f"({quote(head[names_line].strip(), 60)}); remove `columns` from the "
                "manifest, it is for files without such a line"
            )
        sep = _sniff_delimiter(head[data_line])
        fields = len(_split(head[data_line], sep))
        if fields != len(columns):
            raise RawFormatError(
                f"{where}line {data_line + 1} has {fields} fields, the manifest's columns "
                f"name {len(columns)}"
            )
        names_line, raw_names = data_line - 1, list(columns)
    elif names_line is None and data_line is None:
        raise RawFormatError(f"{where}no line of column names before the data")
    elif names_line is None:
        raise RawFormatError(
            f"{where}line {data_line + 1} holds numbers, not column names (an "
            "export without a header, such as MATLAB's save -ascii): name its columns in "
            'the manifest, e.g. columns = ["time (s)", "displacement (mm)", "force (N)"]'
        )
    names_at = names_line
    if not columns:
        sep = _sniff_delimiter(head[names_line])
        raw_names = _split(head[names_line], sep)
        above = next((i for i in range(names_line - 1, -1, -1) if head[i].strip()), None)
        if above is not None and _is_unit_row(raw_names):
            # a test machine's export (MTS TestSuite, 793): names, then a line of units
            upper = _split(head[above], _sniff_delimiter(head[above]))
            if len(upper) == len(raw_names):
                raw_names = [
                    f"{n} ({u})" if u else n for n, u in zip(upper, raw_names, strict=True)
                ]
                names_at = above
    names, units = _names_units(raw_names, where, None if columns else names_at + 1)
    preamble = {
        f"line {i + 1}": head[i].strip() for i in range(max(names_at, 0)) if head[i].strip()
    }
    if fmt == "auto":  # a preamble or tabs: a test machine's export; else plain CSV
        fmt = "mts_text" if preamble or sep == "\t" else "csv"
    first_cells = _split(head[data_line], sep) if data_line is not None else []
    # a European export writes 0,25 where the columns are split by ; or tabs
    decimal = "," if sep != "," and any(re.match(r"^[-+]?\d*,\d+", c) for c in first_cells) else "."
    stamps = tuple(
        n
        for n, c in zip(names, first_cells, strict=False)
        if c and not _is_number(c.replace(",", ".")) and _STAMP.match(c)
    )
    numeric = [n for n in names if n not in stamps]
    cols, _, texts, texty = _read_numeric(
        path, names_line + 1, names, sep, numeric, where, decimal, stamps, text_ok=True
    )
    first = names_line + 2
    for name in [k for k, c in cols.items() if not k and np.isnan(c).all()]:
        # a separator at each line's end (as MATLAB's and Snap-Master's writers put
        # it): an unnamed column with nothing in it, not a channel
        del cols[name]
        units.pop(name, None)
    tcol = _table_time(names, units, stamps, time_column, where)
    warnings: list[str] = []
    unusable = {}
    for name, (r, text) in texty.items():
        # a notes or status column: refused only where a channel or the time uses it
        unusable[name] = f"{where}line {first + r}: {name!r} is not a number: {quote(text, 16)}"
        warnings.append(
            f"{path.name}: column {name!r} holds text (line {first + r}: "
            f"{quote(text, 16)}), not numbers; no channel may use it"
        )
    truncated = _last_line_truncated(path)
    n = len(next(iter(cols.values()))) if cols else len(next(iter(texts.values())))
    if tcol in stamps:
        # an interrupted write's partial last stamp is dropped by _finish, unread
        time, started = _stamp_seconds(texts[tcol][: n - truncated], tcol, where, first)
        time = np.append(time, time[-1:]) if truncated else time
        if started:
            preamble["Started"] = started
    elif tcol is None:
        said = None if rate else _header_rate(preamble)
        if not rate and said is None:
            named = "the manifest's columns name" if columns else "the file names"
            raise RawFormatError(
                f"{where}{named} no time column (expected 'Time (s)' or 'time [s]'): name "
                'it in the manifest (time_column = "...") or give sample_rate_hz'
            )
        if said is not None:
            rate, line = said
            warnings.append(
                f"{path.name}: no time column; timed by its header's {quote(line, 40)} "
                f"({rate:g} Hz)"
            )
        time = np.arange(n) / rate
    else:
        _bare_time(path, tcol, units, "column", warnings)
        time = np.zeros(n)
    table = _finish(
        path, fmt, cols, units, preamble, [], time, first, where, warnings, truncated, unusable
    )
    return table if tcol is None or tcol in stamps else _time_from(table, tcol)


_HEADER_RATE = re.compile(
    r"(sampl\w*|scan|acquisition)[ _-]*(rate|frequency|freq)\b\W*([0-9][0-9.eE+-]*)\s*(k?hz)?",
    re.IGNORECASE,
)
_HEADER_STEP = re.compile(
    r"(sampl\w*[ _-]*interval|delta[ _]?[xt]|time[ _-]*step)\b\W*([0-9][0-9.eE+-]*)\s*(ms|s)?\b",
    re.IGNORECASE,
)


def _header_rate(preamble: dict[str, str]) -> tuple[float, str] | None:
    """The sample rate [Hz] a table's preamble states (``Sample rate: 1 kHz``,
    ``Sampling Interval, 0.001``, LabVIEW's ``Delta_X``) and the line that says it."""
    for line in preamble.values():
        m = _HEADER_RATE.search(line)
        if m and _is_number(m.group(3)) and float(m.group(3)) > 0:
            return float(m.group(3)) * (1e3 if (m.group(4) or "").lower() == "khz" else 1), line
        m = _HEADER_STEP.search(line)
        if m and _is_number(m.group(2)) and float(m.group(2)) > 0:
            step = float(m.group(2)) * (1e-3 if (m.group(3) or "").lower() == "ms" else 1)
            return 1.0 / step, line
    return None


def _is_unit_row(cells: list[str]) -> bool:
    """A line of units under the names (``sec, mm, kN``): no numbers, and at least half
    its cells, and one, units vscreen knows (``(mm)`` or ``[mm]`` too)."""
    bare = [c.strip().strip("()[]") for c in cells]
    if any(_is_number(c) for c in bare if c):
        return False
    # a lone C, F or K is a column's symbol as often as a temperature unit: not counted
    known = sum(
        bool(c) and known_unit(c) and not (len(c) == 1 and is_temperature_unit(c)) for c in bare
    )
    return known >= 1 and 2 * known >= len(bare)


def _table_time(
    names: list[str], units: dict, stamps: tuple[str, ...], wanted: str | None, where: str
) -> str | None:
    """The time column: ``wanted`` (the manifest's `time_column`), else one named as
    :data:`TABLE_TIME_NAMES` (numbers before stamps), else the only column of stamps."""
    if wanted is not None:
        found = _matches(names, units, wanted)
        if found:
            return found[0]
        raise RawFormatError(
            f"{where}time_column {quote(wanted)} is not a column of the file (it has "
            f"{quote_list(names)})"
        )
    timed = [n for n in names if split_unit(n)[0].lower() in TABLE_TIME_NAMES]
    timed.sort(key=lambda n: n in stamps)
    if timed:
        return timed[0]
    return stamps[0] if len(stamps) == 1 else None


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


MAT_MIN_SAMPLES = 10
"""Samples a MAT-file matrix needs to be taken for a record (a 3x3 parameter matrix is not)."""


def _is_time(name: str) -> bool:
    """A MAT-file time vector: :data:`TIME_NAMES`, a struct's field ``s.time`` too."""
    return name.lower().rsplit(".", 1)[-1] in TIME_NAMES


MAT_NUMERIC = {
    "double",
    "single",
    "int8",
    "int16",
    "int32",
    "int64",
    "uint8",
    "uint16",
    "uint32",
    "uint64",
    "logical",
}
"""MATLAB classes of a v7.3 MAT-file's datasets that hold numbers."""


def _mat_kind(value) -> str:
    """What a MAT-file variable without numbers is, in a user's words."""
    from scipy.io.matlab import MatlabFunction, MatlabOpaque

    if isinstance(value, MatlabOpaque):
        # MCOS objects (Simulink's default To Workspace format, timeseries) are
        # stored in a form only MATLAB reads
        return "a MATLAB object (a timeseries?) only MATLAB can read"
    if isinstance(value, MatlabFunction):
        return "a function handle"
    if isinstance(value, str):
        return "text"
    a = np.asarray(value)
    if a.dtype.kind == "O":
        return "a cell array"
    if a.dtype.kind == "c":
        return "complex numbers"
    return "empty" if a.size == 0 else f"of type {a.dtype}"


def _mat_variables(path: Path, where: str) -> dict[str, np.ndarray]:
    """Every numeric array of a MAT-file by name (struct fields as ``s.field``), in
    MATLAB's orientation (rows x columns). A file with none is refused, naming what
    its variables are instead."""
    from scipy.io import loadmat
    from scipy.io.matlab import MatReadError

    other: dict[str, str] = {}

    def flat(prefix: str, value, out: dict) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                flat(f"{prefix}.{k}" if prefix else k, v, out)
            return
        a = np.asarray(value)
        if a.dtype.kind in "iuf" and a.size:
            out[prefix] = a.astype(np.float64)
        else:
            other[prefix] = _mat_kind(value)

    out: dict[str, np.ndarray] = {}
    try:
        data = loadmat(path, squeeze_me=True, simplify_cells=True)
        for k, v in data.items():
            if not k.startswith("__"):
                flat(k, v, out)
    except NotImplementedError:  # v7.3: an HDF5 file, arrays stored transposed
        try:
            with h5py.File(path, "r") as h5:

                def visit(name, obj):
                    if not isinstance(obj, h5py.Dataset) or name.startswith("#"):
                        return  # MATLAB's own (#refs#, #subsystem#: objects' storage)
                    if obj.attrs.get("MATLAB_empty", 0):
                        return  # an empty array, stored as its dimensions
                    cls = obj.attrs.get("MATLAB_class", b"double")
                    cls = cls.decode() if isinstance(cls, bytes) else str(cls)
                    if cls not in MAT_NUMERIC or obj.dtype.kind not in "iuf":
                        # text is stored as uint16, an object as uint32 references
                        other[name.replace("/", ".")] = {
                            "char": "text",
                            "cell": "a cell array",
                        }.get(cls, "a MATLAB object (a timeseries?) only MATLAB can read")
                        return
                    a = np.asarray(obj[()], np.float64).T
                    # a MATLAB vector is 1 x N or N x 1; scipy squeezes v5 ones too
                    out[name.replace("/", ".")] = a.ravel() if 1 in a.shape else a

                h5.visititems(visit)
        # a damaged HDF5 file fails in h5py's object visits too (RuntimeError, KeyError)
        except (OSError, RuntimeError, ValueError, TypeError, KeyError, IndexError) as exc:
            why = " ".join(str(exc).split())
            raise RawFormatError(f"{where}not a readable MAT-file v7.3 ({why})") from None
    except (MatReadError, ValueError, TypeError, OSError, IndexError, KeyError, zlib.error) as exc:
        why = " ".join(str(exc).split())
        raise RawFormatError(f"{where}not a readable MAT-file ({why})") from None
    if not out:
        held = "; ".join(f"{quote(k)}: {v}" for k, v in list(other.items())[:6])
        raise RawFormatError(
            f"{where}no numeric variable in the MAT-file"
            + (
                f" ({held}): in MATLAB, save the signals as numeric arrays (To Workspace "
                "as 'Array' or 'Structure With Time', or x = ts.Data; t = ts.Time)"
                if other
                else ""
            )
        )
    return out


def _time_value_pairs(found: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The MAT-file's two-column matrices (N x 2 or 2 x N) of a record's length whose first
    column is an increasing time, as N x 2, where they share that time (those of the
    first one's length and time; {} when fewer than two do)."""
    pairs: dict[str, np.ndarray] = {}
    for k, v in found.items():
        if v.ndim == 2 and 2 in v.shape and max(v.shape) >= MAT_MIN_SAMPLES:
            m = v if v.shape[1] == 2 else v.T
            if np.all(np.diff(m[:, 0]) > 0):
                pairs[k] = m
    if not pairs:
        return {}
    t = next(iter(pairs.values()))[:, 0]
    tol = 1e-9 * max(1.0, float(np.max(np.abs(t))))
    same = {
        k: m
        for k, m in pairs.items()
        if m.shape[0] == t.size and np.allclose(m[:, 0], t, rtol=0, atol=tol)
    }
    return same if len(same) >= 2 else {}


def _shape(a: np.ndarray) -> str:
    return "x".join(str(n) for n in a.shape) if a.ndim else "1x1"


def _read_mat(
    path: Path,
    where: str,
    columns: tuple[str, ...],
    matrix: str | None,
    rate: float | None,
    time_column: str | None = None,
) -> RawTable:
    """A MAT-file as a table (see the module docstring)."""
    found = _mat_variables(path, where)
    header = {f"variable {k}": _shape(v) for k, v in found.items()}
    warnings: list[str] = []
    if columns:
        fits = {
            k: v
            for k, v in found.items()
            if v.ndim == 2 and len(columns) in v.shape and max(v.shape) >= MAT_MIN_SAMPLES
        }
        if matrix is not None:
            if matrix not in found:
                raise RawFormatError(
                    f"{where}no variable {quote(matrix)} (it has {quote_list(found)})"
                )
            fits = {matrix: found[matrix]} if matrix in fits else {}
            if not fits:
                raise RawFormatError(
                    f"{where}matrix {quote(matrix)} is {_shape(found[matrix])}: not a record "
                    f"of {len(columns)} columns as `columns` names"
                )
        if len(fits) != 1:
            which = ", ".join(f"{k} ({_shape(v)})" for k, v in (fits or found).items())
            raise RawFormatError(
                f"{where}`columns` names {len(columns)} columns; "
                + (
                    f'several matrices have them: {which}; say which with matrix = "name"'
                    if fits
                    else f"no matrix has that many: {which}"
                )
            )
        ((name, m),) = fits.items()
        m = m if m.shape[1] == len(columns) else m.T
        names, units = _names_units(list(columns), where, None)
        cols = {n: np.array(m[:, k]) for k, n in enumerate(names)}
        header["matrix"] = name
    else:
        vectors = {k: v for k, v in found.items() if v.ndim == 1 and v.size > 1}
        if not vectors and (pairs := _time_value_pairs(found)):
            # one [time, value] matrix per signal (Simulink's 'Array' with time, a lab's
            # own dist1 = [t, x]): their values are the columns, their time the record's
            vectors = {"time": next(iter(pairs.values()))[:, 0]}
            vectors |= {k: m[:, 1] for k, m in pairs.items()}
            warnings.append(
                f"{path.name}: {', '.join(pairs)} are [time, value] pairs with one time: "
                "read as the record's columns and its time"
            )
        if not vectors:
            mats = ", ".join(f"{k} ({_shape(v)})" for k, v in found.items() if v.ndim == 2)
            raise RawFormatError(
                f"{where}no vector variables"
                + (
                    f", only matrices {mats}: name a matrix's columns in the manifest, e.g. "
                    'columns = ["time (s)", "displacement (mm)", "force (N)"]'
                    if mats
                    else ""
                )
            )
        tname = time_column if time_column in vectors else None
        tname = tname or next((k for k in vectors if _is_time(k)), None)
        lengths = [v.size for v in vectors.values()]
        n = vectors[tname].size if tname else max(set(lengths), key=lambda L: (lengths.count(L), L))
        cols = {k: v for k, v in vectors.items() if v.size == n}
        units = dict.fromkeys(cols, "")
        other = sorted(set(vectors) - set(cols))
        if other:
            warnings.append(
                f"{path.name}: variables of another length than the record's {n} samples "
                f"left out: {', '.join(f'{k} ({vectors[k].size})' for k in other)}"
            )
    if time_column is not None and time_column not in cols:
        raise RawFormatError(
            f"{where}time_column {quote(time_column)} is not a vector of the record (it has "
            f"{quote_list(cols)})"
        )
    tcol = time_column or next((k for k in cols if _is_time(k)), None)
    n = len(next(iter(cols.values())))
    if tcol is None and not rate:
        raise RawFormatError(
            f"{where}no time variable ({' or '.join(TIME_NAMES)}) and no sample_rate_hz "
            "in the manifest: give one"
        )
    if tcol is None:
        return _finish(
            path, "mat", cols, units, header, [], np.arange(n) / rate, 1, where, warnings, False
        )
    _bare_time(path, tcol, units, "variable", warnings)
    table = _finish(path, "mat", cols, units, header, [], np.zeros(n), 1, where, warnings, False)
    return _time_from(table, tcol)


def _workbook_kind(path: Path) -> str:
    """'xlsx' for an Office Open XML workbook, 'xls' for Excel 97-2003's, else ''."""
    with open(path, "rb") as fh:
        magic = fh.read(8)
    if magic.startswith(b"PK\x03\x04") and path.suffix.lower() in (".xlsx", ".xlsm"):
        return "xlsx"
    if magic == b"\xd0\xcf\x11\xe0\xa1\xb1\x1a\xe1" and path.suffix.lower() == ".xls":
        return "xls"
    return ""


def _cell_text(value) -> str:
    """A workbook cell as the text reader reads it (dates and times as ISO stamps)."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, int | float):
        return repr(float(value))
    if isinstance(value, datetime):
        return value.isoformat(" ")
    if isinstance(value, timedelta):  # a duration cell: seconds
        return repr(value.total_seconds())
    if hasattr(value, "isoformat"):  # a date or a time of day
        return value.isoformat()
    return re.sub(r"[\t\r\n]+", " ", str(value))


def _read_xlsx(
    path: Path,
    where: str,
    columns: tuple[str, ...],
    time_column: str | None,
    rate: float | None,
    sheet: str | None,
) -> RawTable:
    """An Excel workbook's sheet, read as a text table whose lines are the sheet's rows
    (messages give the row as the line): the first sheet, or ``sheet``."""
    import openpyxl

    try:
        book = openpyxl.load_workbook(path, read_only=True, data_only=True)
    except (zipfile.BadZipFile, KeyError, ValueError, OSError) as exc:
        raise RawFormatError(f"{where}not a readable .xlsx workbook ({exc})") from None
    try:
        if sheet is not None and sheet not in book.sheetnames:
            raise RawFormatError(
                f"{where}no sheet {quote(sheet)} (it has {quote_list(book.sheetnames)})"
            )
        ws = book[sheet] if sheet is not None else book.worksheets[0]
        ws.reset_dimensions()  # some programs write a wrong used range (A1:A1)
        with tempfile.TemporaryDirectory() as tmpdir:
            tmp = Path(tmpdir) / f"{path.stem}.txt"
            with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
                for row in ws.iter_rows(min_row=1, values_only=True):
                    cells = [_cell_text(v) for v in row]
                    while cells and not cells[-1]:
                        cells.pop()
                    fh.write("\t".join(cells) + "\n")
            try:
                table = _read_table(tmp, "csv", where, columns, time_column, rate)
            except RawFormatError as exc:
                if sheet is not None or len(book.sheetnames) < 2:
                    raise
                raise RawFormatError(
                    f"{exc} (in its first sheet, {quote(ws.title)}; the workbook has "
                    f'{quote_list(book.sheetnames)}: name the record\'s with sheet = "...")'
                ) from None
    finally:
        book.close()
    return dc.replace(
        table,
        path=path,
        format="xlsx",
        header={**table.header, "sheet": ws.title},
        warnings=[w.replace(tmp.name, f"{path.name} (sheet {ws.title!r})") for w in table.warnings],
    )


def _is_mat(path: Path) -> bool:
    """MAT-files of every version begin with a text header 'MATLAB ...'."""
    with open(path, "rb") as fh:
        return fh.read(6) == b"MATLAB"


def read_raw(
    path: str | Path,
    fmt: str = "auto",
    columns: tuple[str, ...] = (),
    matrix: str | None = None,
    sample_rate_hz: float | None = None,
    time_column: str | None = None,
    sheet: str | None = None,
    resample_hz: float | None = None,
) -> RawTable:
    """Read one raw file; see the module docstring for the formats.

    ``columns`` names the columns (with units, ``"force (N)"``) of a ``csv`` or
    ``mts_text`` file that has no line of names, or of a MAT-file's matrix
    (``matrix``, when it has several); ``sample_rate_hz`` times a file without a
    time column or vector; ``time_column`` names the time column or vector where
    it is not called ``time`` (or, in a text table, another name of
    :data:`TABLE_TIME_NAMES`); ``sheet`` picks a workbook's sheet (default the first);
    ``resample_hz`` interpolates a record sampled at irregular times onto that rate.

    Raises
    ------
    RawFormatError
        One line naming the file (and the line, where there is one).
    FileNotFoundError
        When the file is missing.
    """
    path = Path(path)
    where = f"{path}: "
    if not path.is_file():
        raise FileNotFoundError(2, "raw file not found", str(path))
    try:
        if fmt == "auto" and _is_mat(path):
            fmt = "mat"
        if fmt in ("auto", "xlsx") and _workbook_kind(path) == "xls":
            raise RawFormatError(
                f"{where}an Excel 97-2003 workbook (.xls), which vscreen does not read: "
                "save it as .xlsx or CSV"
            )
        if fmt == "auto" and _workbook_kind(path) == "xlsx":
            fmt = "xlsx"
        if fmt == "auto":
            with _open_text(path) as fh:
                first = fh.readline()
            fmt = "logger_csv" if first.lower().startswith("header size") else "auto"
        if fmt == "mat":
            table = _read_mat(path, where, tuple(columns), matrix, sample_rate_hz, time_column)
        elif fmt == "logger_csv":
            if columns:
                raise RawFormatError(
                    f"{where}a logger export names its own columns; remove `columns`"
                )
            table = _read_logger_csv(path, where)
        elif fmt in ("csv", "mts_text", "auto"):
            table = _read_table(path, fmt, where, tuple(columns), time_column, sample_rate_hz)
        elif fmt == "xlsx":
            table = _read_xlsx(path, where, tuple(columns), time_column, sample_rate_hz, sheet)
        else:
            raise RawFormatError(
                f"{where}unknown format {quote(fmt)} (logger_csv, csv, mts_text, mat, xlsx)"
            )
    except (EOFError, gzip.BadGzipFile, zlib.error) as exc:
        # EOFError: a .gz cut short; BadGzipFile: CRC or length check failed
        raise RawFormatError(
            f"{where}damaged gzip file ({exc}); copy it again from the logger"
        ) from None
    if resample_hz is not None:
        table = _resampled(table, resample_hz, where)
    _check_time(table, where)
    return table


RESAMPLE_GAP = 3.0
"""A step longer than this many mean steps is a gap that resampling would fill with
invented samples: refused [-]."""


def _resampled(table: RawTable, rate: float, where: str) -> RawTable:
    """``table`` linearly interpolated onto a uniform ``rate`` [Hz] over its span.

    For samples taken at irregular times (a software-timed logger), as the manifest's
    ``resample_hz`` asks; within half to twice the file's mean rate (no aliasing, no
    invented detail), and across no gap.
    """
    t = table.time
    _check_increasing(t, "time [s]", where, table.first_data_line)
    dt = np.diff(t)
    mean = float(t[-1] - t[0]) / dt.size
    if not 0.5 <= rate * mean <= 2.0:
        raise RawFormatError(
            f"{where}resample_hz = {rate:g} Hz is not within half to twice the file's mean "
            f"rate, {1 / mean:.6g} Hz"
        )
    if dt.max() > RESAMPLE_GAP * mean:
        r = int(np.argmax(dt)) + 1
        raise RawFormatError(
            f"{where}line {table.line(r)}: a gap of {dt[r - 1]:.6g} s ({dt[r - 1] / mean:.1f} "
            "mean steps); resampling would invent its samples: split the file there"
        )
    grid = t[0] + np.arange(int(np.floor((t[-1] - t[0]) * rate + 1e-9)) + 1) / rate
    cols = {k: np.interp(grid, t, v) for k, v in table.columns.items()}
    warnings = [
        *table.warnings,
        f"{table.path.name}: sample times irregular (steps {1e3 * dt.min():.3g}-"
        f"{1e3 * dt.max():.3g} ms, mean {1e3 * mean:.3g} ms); resampled to {rate:g} Hz by "
        "linear interpolation (resample_hz); later messages' line numbers are approximate",
    ]
    # events keep their place in time
    rows = np.searchsorted(grid, t[[r for r, _ in table.events]]) if table.events else []
    events = [(int(min(r, grid.size - 1)), e) for r, (_, e) in zip(rows, table.events, strict=True)]
    return dc.replace(table, columns=cols, time=grid, warnings=warnings, events=events)


def _check_increasing(x: np.ndarray, what: str, where: str, first_line: int) -> None:
    """Refuse NaN or non-increasing values of a time base, naming the line."""
    if np.isnan(x).any():
        r = int(np.argmax(np.isnan(x)))
        raise RawFormatError(f"{where}line {first_line + r}: {what} is not a number")
    bad = np.diff(x) <= 0
    if bad.any():
        r = int(np.argmax(bad)) + 1
        raise RawFormatError(
            f"{where}line {first_line + r}: {what} {x[r]:.6g} does not increase (previous "
            f"{x[r - 1]:.6g}); the file is not in time order"
        )


STAMP_TICKS = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)
"""Clock ticks [s] a time column may be rounded to (10 ms ... 1 us), coarsest first."""

SIGNIFICANT_DIGITS = range(4, 9)
"""Significant digits a time column may be printed to (MATLAB's and C's ``%g`` write 5
or 6: 12.3626 s, a 0.1 ms step where the record's 3 kHz samples are 0.33 ms apart)."""


def _rounding(t: np.ndarray):
    """Candidate roundings of a time column: (description, per-sample resolution [s])."""
    rel = t - t[0]
    for q in STAMP_TICKS:
        if np.all(np.abs(rel / q - np.round(rel / q)) < 1e-3):
            yield f"rounded to {1e3 * q:g} ms", np.full(t.size, q)
            break
    # each time to its own decade's resolution: coarser the later the record
    decade = np.floor(np.log10(np.maximum(np.abs(t), 1e-12)))
    for d in SIGNIFICANT_DIGITS:
        q = 10.0 ** (decade - d + 1)
        if np.all(np.abs(t / q - np.round(t / q)) < 1e-3):
            yield f"printed to {d} significant digits (steps of up to {1e3 * q.max():g} ms)", q
            break


def _rounded_regular(t: np.ndarray) -> tuple[np.ndarray, str, float] | None:
    """The regular sample times that rounded times stand for.

    Millisecond stamps of a 300 Hz record step 3 or 4 ms, of a 1024 Hz one 0 or 1 ms;
    a 3 kHz record's times printed to 6 significant digits step 0.3 or 0.4 ms past
    10 s: neither a jitter of the samples nor a time order problem. When every time is
    a whole number of its resolution (a clock tick, or its last printed digit) and lies
    within 0.6 of it from one regular rate (the least-squares line weighed by each
    time's resolution, shifted to be nearest all of them), returns that line's times,
    how the times were rounded and the largest deviation [s]; else None.
    """
    if t.size < 3:
        return None
    k = np.arange(t.size, dtype=np.float64)
    for how, q in _rounding(t):
        # each time weighed by its resolution: the finely printed early ones fix the line
        slope, icpt = np.polyfit(k, t, 1, w=1.0 / q)
        r = t - (icpt + slope * k)
        # exact halves round one way and the other: least squares is not then the line
        # nearest every time, its offset is
        shift = minimize_scalar(
            lambda c, r=r, q=q: float(np.max(np.abs(r - c) / q)),
            bounds=(float(r.min()), float(r.max()) + 1e-300),
            method="bounded",
            options={"xatol": 1e-3 * float(q.min())},
        ).x
        line = icpt + shift + slope * k
        dev = np.abs(t - line)
        # fewer than 5 samples per tick: a gap of a sample would be invisible
        if slope >= 0.2 * float(q.max()) and np.all(dev <= 0.6 * q):
            return line, how, float(dev.max())
    return None


def _check_time(table: RawTable, where: str) -> None:
    t = table.time
    dt = np.diff(t)
    med = float(np.median(dt)) if dt.size else 0.0
    if dt.size and ((dt <= 0).any() or (np.abs(dt - med) > 0.05 * med).any()):
        regular = _rounded_regular(t) if np.isfinite(t).all() else None
        if regular is not None:
            grid, how, dev = regular
            table.time[:] = grid
            table.warnings.append(
                f"{table.path.name}: times {how}; read as the regular "
                f"{1 / (grid[1] - grid[0]):.6g} Hz samples they round (within "
                f"{1e3 * dev:.2g} ms)"
            )
    _check_increasing(t, "time [s]", where, table.first_data_line)
    dt = np.diff(t)
    med = float(np.median(dt))
    jitter = np.abs(dt - med) > 0.05 * med
    if jitter.any():
        r = int(np.argmax(jitter)) + 1
        big = dt > 1.5 * med
        if big.any():
            r = int(np.argmax(big)) + 1
            table.warnings.append(
                f"{table.path.name}: line {table.line(r)}: gap of "
                f"{dt[r - 1]:.6g} s in time (sampling interval {med:.6g} s)"
            )
        else:
            raise RawFormatError(
                f"{where}line {table.line(r)}: sampling interval {dt[r - 1]:.6g} s differs from "
                f"the median {med:.6g} s by more than 5 % (jittery time base); resample first "
                "(a damper record: resample_hz = ... in the manifest)"
            )
    if not math.isfinite(med) or med <= 0:
        raise RawFormatError(f"{where}no valid sampling interval")


OUTLIER_SPREADS = 3.0
"""A sample is a gross outlier when it lies further than this many times the channel's
1-99 % range from the median of its 7-sample neighbourhood."""


def gross_outliers(x: np.ndarray) -> np.ndarray:
    """Mask of finite samples far outside the channel's own range (a logger glitch, 1e30).

    Robust: the 1-99 % range ignores up to 1 % of wild values, and a sample is
    compared with the median of its 7-sample neighbourhood, which follows a
    signal's steps and reversals (an MR damper's square-ish force) but not a
    lone spike. Material impacts on an accelerometer stay inside the ADC range
    and are far smaller than this limit.
    """
    from scipy.ndimage import median_filter

    finite = np.isfinite(x)
    if finite.sum() < 8:
        return np.zeros(x.size, bool)
    lo, hi = np.percentile(x[finite], [1.0, 99.0])
    spread = max(hi - lo, 1e-9 * max(abs(lo), abs(hi)), 1e-300)
    filled = x if finite.all() else np.interp(np.arange(x.size), np.flatnonzero(finite), x[finite])
    local = median_filter(filled, size=7, mode="nearest")
    return finite & (np.abs(filled - local) > OUTLIER_SPREADS * spread)


def repair_bad_samples(x: np.ndarray, name: str, raw: RawTable, warnings: list[str]) -> np.ndarray:
    """Repair a few isolated bad samples of channel ``name`` (with a warning); refuse many.

    Bad: NaN, infinite, or a gross outlier (:func:`gross_outliers`). Up to
    0.1 % of the channel in runs of at most 3 samples are linearly
    interpolated; more is an error naming the first line.
    """
    nonfinite = ~np.isfinite(x)
    outlier = gross_outliers(x)
    bad = nonfinite | outlier
    if not bad.any():
        return x
    rows = np.flatnonzero(bad)
    runs = np.split(rows, np.flatnonzero(np.diff(rows) > 1) + 1)
    what = " and ".join(
        w
        for w, m in (("NaN or infinite", nonfinite), ("outlier (far outside its range)", outlier))
        if m.any()
    )
    if rows.size > 0.001 * x.size or max(len(r) for r in runs) > 3:
        raise RawFormatError(
            f"{raw.path}: line {raw.line(int(rows[0]))}: channel {quote(name)} has "
            f"{rows.size} {what} samples, too many to repair (at most 0.1 % in runs of 3)"
        )
    good = ~bad
    x = x.copy()
    x[bad] = np.interp(rows, np.flatnonzero(good), x[good])
    lines = ", ".join(str(raw.line(int(r))) for r in rows[:10])
    warnings.append(
        f"{raw.path.name}: channel {quote(name)}: {rows.size} {what} samples (lines "
        f"{lines}{', ...' if rows.size > 10 else ''}) linearly interpolated"
    )
    return x


CLIP_RUN = 3
"""Consecutive samples at a rail that make a saturation (with a fast approach) [-]."""
CLIP_APPROACH = 0.25
"""Approach speed, as a fraction of the channel's fast slope (99th percentile of the
sample-to-sample change), above which a flat run at a rail is saturation [-]."""


def _heading_past(x3: np.ndarray, value: float, side: float) -> float:
    """How far past ``value`` (the channel's maximum, ``side`` +1, or its minimum,
    -1) [the file's unit] a signal arriving through the three samples ``x3`` (the
    last nearest it) was heading: the vertex of the parabola through them, less
    ``value``; infinite where it did not slow down.

    A rounded peak that quantises to a few equal samples has slowed onto its top
    (the vertex there); a signal cut at a rail was heading well beyond it.
    """
    z0, z1, z2 = side * (np.asarray(x3, float) - value)
    slope = (3.0 * z2 - 4.0 * z1 + z0) / 2.0  # toward the value: positive
    curve = z2 - 2.0 * z1 + z0
    if slope <= 0.0:
        return -math.inf
    if curve >= 0.0:
        return math.inf
    return float(z2 + slope**2 / (-2.0 * curve))


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of the runs of True in ``mask``."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def column_unit(table: RawTable, name: str) -> str:
    """The unit the file writes for the channel a manifest calls ``name`` ('' when it
    writes none or has no such column; :func:`column_key` raises as there)."""
    return table.units.get(column_key(table, name) or "", "")


def _unit_of(raw: RawTable, name: str) -> str:
    unit = column_unit(raw, name)
    if not unit and raw.in_volts(name):
        unit = "V"
    return f" {unit}" if unit else ""


def check_clipping(
    x: np.ndarray,
    name: str,
    raw: RawTable,
    limits: tuple[float, float] | None = None,
    si: tuple[float, str] | None = None,
) -> None:
    """Refuse a saturated channel; a channel that never changes carries no signal.

    Saturation is a sample at a declared range limit (``limits``, in the
    file's unit), or a run of at least :data:`CLIP_RUN` samples at the
    channel's maximum or minimum that the signal reaches moving fast toward it
    and still heading beyond it (its change over the two samples before the run,
    or after it, and how far past the run the parabola through those three
    samples peaks, :func:`_heading_past`, are each at least :data:`CLIP_APPROACH`
    of the channel's fast slope). A piston resting at one end of its stroke, or
    a slow rounded reversal that sits a few samples on one quantisation step,
    arrives slowly; a sharp peak (an impact's ringing on an accelerometer logged
    at 2 kHz, four digits: three samples at 1.7990 V) slows onto its top; neither
    is saturation. ``si`` (scale, unit) adds the limit in SI to the message.
    """
    if x.size and x.max() == x.min():
        raise RawFormatError(
            f"{raw.path}: channel {quote(name)} is constant at {x[0]:g} over the whole file: "
            "no signal (sensor not connected, or the wrong channel?)"
        )
    unit = _unit_of(raw, name)

    def said(value: float) -> str:
        return f"{value:g}{unit}" + (f" (= {si[0] * value:.4g} {si[1]})" if si else "")

    if limits is not None:
        for value, side, at in (
            (limits[1], "upper", x >= limits[1]),
            (limits[0], "lower", x <= limits[0]),
        ):
            if at.any():
                raise RawFormatError(
                    f"{raw.path}: line {raw.line(int(np.argmax(at)))}: channel {name!r} is "
                    f"clipped at its declared {side} limit {said(value)} ({int(at.sum())} "
                    "samples); the test saturated the sensor or the logger range"
                )
    step = np.abs(np.diff(x))
    fast = float(np.percentile(step, 99)) if step.size else 0.0
    for value, side, sign in ((x.max(), "upper", 1.0), (x.min(), "lower", -1.0)):
        at = x == value
        clipped = []
        for a, b in _runs(at):
            if b - a < CLIP_RUN:
                continue
            # the run's approach (or departure), in time order toward the run
            ends = [x[a - 3 : a]] if a >= 3 else []
            ends += [x[b : b + 3][::-1]] if b + 3 <= x.size else []
            if any(
                abs(float(e[-1] - e[0])) / 2 >= CLIP_APPROACH * fast > 0
                and _heading_past(e, value, sign) >= CLIP_APPROACH * fast
                for e in ends
            ):
                clipped.append((a, b))
        if clipped:
            a = clipped[0][0]
            n = sum(b - a for a, b in clipped)
            raise RawFormatError(
                f"{raw.path}: line {raw.line(a)}: channel {name!r} is clipped at its {side} "
                f"limit {said(value)} ({len(clipped)} flat runs, {n} samples, reached "
                "moving fast); the test saturated the sensor or the logger range"
            )
