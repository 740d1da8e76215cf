"""The campaign manifest (``campaign.toml``): what the raw files are and how to read them.

The format is documented with a complete example in ``docs/formats.md``. This
module parses and validates it; every problem is one line naming the manifest
and the key (``damper_test[2].force_channel: ...``).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from vscreen.model.errors import VscreenError, quote
from vscreen.model.params import (
    MACHINE_KEYS,
    ModelParams,
    ParameterError,
    dotted_info,
    get_dotted,
    in_tables,
)
from vscreen.model.sensors import SENSOR_MODELS
from vscreen.pipeline.paramfile import params_from_dict

__all__ = [
    "Accelerometer",
    "CONTROLS",
    "DamperTest",
    "Logger",
    "Manifest",
    "ManifestError",
    "ScreenRun",
    "accelerometer_table",
    "load_manifest",
]

FORMATS = ("auto", "logger_csv", "csv", "mts_text", "mat", "xlsx")
SEGMENTATIONS = ("events", "current_channel", "schedule", "file", "level_history")
EXCITATIONS = ("sine", "sweep", "random")
CONTROLS = {"current_a": "A", "voltage_v": "V"}
"""The damper's control input: manifest key -> unit of its levels."""


class ManifestError(VscreenError, ValueError):
    """The manifest is invalid or does not match the files; one line, naming the key."""


@dataclass(frozen=True)
class DamperTest:
    """One MTS record: a file, its channels, and the current of each segment."""

    name: str
    file: Path
    format: str
    force_channel: str
    displacement_channel: str
    amplitude_mm: float | None
    """Nominal stroke amplitude [mm]; optional for a sweep or random test."""
    frequency_hz: float | None
    """Excitation frequency [Hz]; optional for a sweep or random test."""
    excitation: str = "sine"
    """``sine`` (steady, whole periods kept), ``sweep`` or ``random`` (whole moving window)."""
    control: str = "current_a"
    """What the levels are: ``current_a`` [A] or ``voltage_v`` [V]."""
    force_scale: float = 1.0
    """N per file unit of the force column (1 for a column already in a force unit)."""
    force_offset: float | None = None
    """In file units; None: removed per segment (median of the steady window)."""
    force_sign: float = 1.0
    displacement_scale: float = 1.0
    """m per file unit."""
    displacement_offset: float | None = None
    sample_rate_hz: float | None = None
    resample_hz: float | None = None
    """Interpolate the record onto this uniform rate [Hz]: for a rig whose samples are
    taken at irregular times (a software-timed logger); None: a jittery time base is
    refused."""
    segmentation: str = "events"
    levels: tuple[float, ...] = ()
    """Control level of each segment, in the unit of ``control``; with ``segmentation =
    "level_history"`` (one record whose level switches, read from ``current_channel``),
    optionally the low and high level it switches between."""
    current_channel: str | None = None
    current_scale: float = 1.0
    schedule_s: tuple[tuple[float, float], ...] = ()
    force_limits: tuple[float, float] | None = None
    """Declared range of the force channel [file unit]: samples at it are saturated."""
    displacement_limits: tuple[float, float] | None = None
    """Declared range of the displacement channel [file unit]."""
    columns: tuple[str, ...] = ()
    """Names, with units, of the file's columns when it has no line of names (e.g.
    MATLAB's ``save -ascii``), or of a MAT-file's matrix:
    ``("time (s)", "displacement (mm)", "force (N)")``."""
    matrix: str | None = None
    """The MAT-file variable whose columns ``columns`` names, when it holds several."""
    sheet: str | None = None
    """The sheet of an Excel workbook that holds the record (default: its first)."""
    time_column: str | None = None
    """The file's time column (seconds, another time unit, or time stamps) where it is
    not called ``time``, ``Timestamp``, ``Date/Time``, ...; without one, the file
    needs ``sample_rate_hz``."""
    temperature_channel: str | None = None
    """A column of the fluid's (or the damper body's) temperature, in °C, °F or K:
    its mean and range over each segment's window go into the store, the JSON and
    the disagreement warnings (a viscous force depends on it)."""
    case: str = ""
    """The excitation case the records belong to (``name`` if not given): files of
    one case at other levels are one case to the fit, to ``--holdout`` and to
    leave-one-out, as the segments of one multi-level file are."""
    cases: tuple[str, ...] = ()
    """Per segment, its case, where one file holds several (a stepped sine: strokes
    and frequencies one after the other, at one level or several); () : ``case``."""
    frequencies_hz: tuple[float, ...] = ()
    """Per segment, its nominal frequency [Hz] (with ``cases``); () : ``frequency_hz``."""
    amplitudes_mm: tuple[float, ...] = ()
    """Per segment, its nominal stroke amplitude [mm]; () : ``amplitude_mm``."""

    def nominal(self, k: int) -> tuple[str, float | None, float | None]:
        """Case, nominal frequency [Hz] and amplitude [mm] of segment ``k``."""
        return (
            self.cases[k] if self.cases else self.case,
            self.frequencies_hz[k] if self.frequencies_hz else self.frequency_hz,
            self.amplitudes_mm[k] if self.amplitudes_mm else self.amplitude_mm,
        )

    @property
    def level_unit(self) -> str:
        """Unit of the control levels (``A`` or ``V``)."""
        return CONTROLS[self.control]


@dataclass(frozen=True)
class Logger:
    """The data logger of the screen runs."""

    sample_rate_hz: float
    adc_range_v: tuple[float, float] = (0.0, 3.3)
    adc_bits: int = 16


@dataclass(frozen=True)
class Accelerometer:
    """One ADXL325/326 on the riddle's side wall. Volts -> g: (V - zero_g) / sensitivity."""

    id: str
    model: str
    supply_v: float
    sensitivity_v_per_g: float
    """Nominal (ratiometric datasheet value scaled to the supply) or calibrated."""
    zero_g_v: tuple[float, float] | None
    """Calibrated zero-g levels of X and Y [V]; None: estimated from the rest window of
    each run (nominal supply/2 otherwise). With a rest window they are checked
    against gravity at rest, not used."""
    calibration: str
    position_m: tuple[float, float]
    mount_angle_deg: float
    """Angle of the sensor's X axis from the riddle's l axis, counter-clockwise [deg]."""
    channel_x: str
    channel_y: str
    sign_x: float = 1.0
    sign_y: float = 1.0
    aa_filter_hz: float | None = 50.0
    """Corner of the board's first-order anti-aliasing filter [Hz]; None: no filter."""

    @property
    def range_g(self) -> float:
        return SENSOR_MODELS[self.model].range_g


@dataclass(frozen=True)
class ScreenRun:
    """One accelerometer recording of the screen."""

    name: str
    file: Path
    format: str
    rest_s: tuple[float, float] | None
    motor_on_s: float | None
    motor_off_s: float | None


@dataclass(frozen=True)
class Manifest:
    """A campaign: its folder, its name and what it holds."""

    path: Path
    root: Path
    name: str
    description: str
    damper_tests: tuple[DamperTest, ...] = field(default=())
    text: str = ""
    logger: Logger | None = None
    accelerometers: tuple[Accelerometer, ...] = field(default=())
    screen_runs: tuple[ScreenRun, ...] = field(default=())
    machine: dict = field(default_factory=dict)
    """The ``[machine]`` description as given (a parameter file's tables), {} if none."""
    machine_params: ModelParams = field(default_factory=ModelParams)
    """The model with the machine description over Table 1."""
    machine_file: Path | None = None
    """The parameter file named by ``machine = "..."``, if so."""

    def machine_warnings(self) -> list[str]:
        """What of the machine is Table 1's, not this screen's (screen campaigns only)."""
        if not self.screen_runs:
            return []
        if not self.machine:
            return [
                f"{self.path.name}: no [machine] description: masses, inertias, geometry and "
                "motor are Table 1's (the paper's screen), not measured on this one; "
                "identification and validation assume them"
            ]
        out = []
        for key in MACHINE_KEYS:
            if not in_tables(self.machine, key):
                value, unit = get_dotted(self.machine_params, key), dotted_info(key)["unit"]
                out.append(f"machine.{key}: Table 1 default ({value:g} {unit}), not measured")
        return out


def _get(table: dict, key: str, where: str, kind, required: bool = True, default=None):
    if key not in table:
        if required:
            raise ManifestError(f"{where}{key}: missing")
        return default
    value = table[key]
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ManifestError(f"{where}{key}: expected a number, got {quote(value)}")
        value = float(value)
        if value != value or value in (float("inf"), float("-inf")):
            raise ManifestError(f"{where}{key}: must be finite")
        return value
    if kind is str and not isinstance(value, str):
        raise ManifestError(f"{where}{key}: expected a string, got {quote(value)}")
    return value


def _campaign_file(table: dict, where: str, root: Path, key: str = "file") -> Path:
    """The ``key`` as a path that resolves (symlinks too) inside the campaign folder."""
    rel = _get(table, key, where, str)
    if not rel.strip():
        raise ManifestError(f"{where}{key}: empty")
    path = root / rel
    try:
        inside = path.resolve().is_relative_to(root.resolve())
    except (OSError, RuntimeError):  # a symlink loop
        inside = False
    if not inside:
        raise ManifestError(
            f"{where}{key}: {quote(rel)} lies outside the campaign folder {root}; copy the "
            "file into the folder (raw files are read only from there)"
        )
    return path


def _positive(
    table: dict, key: str, where: str, unit: str, default: float | None = 1.0, required=False
):
    """A scale factor or rate: a finite number > 0 (signs go in *_sign)."""
    value = _get(table, key, where, float, required, default)
    if value is not None and value <= 0:
        hint = "; a reversed axis is force_sign = -1" if "scale" in key else ""
        raise ManifestError(f"{where}{key}: must be > 0 [{unit}], got {value:g}{hint}")
    return value


def _choice(table: dict, key: str, where: str, choices, default: str) -> str:
    value = _get(table, key, where, str, False, default)
    if value not in choices:
        raise ManifestError(
            f"{where}{key}: expected one of {', '.join(choices)}, got {quote(value)}"
        )
    return value


def _name(table: dict, where: str, key: str = "name") -> str:
    name = _get(table, key, where, str)
    if not name.strip():
        raise ManifestError(f"{where}{key}: empty")
    if any(c in name for c in "\n\r\t\0"):
        raise ManifestError(f"{where}{key}: control characters in {quote(name)}")
    return name


def _offset(table, key, where):
    v = table.get(key, "auto")
    if v == "auto":
        return None
    return _get(table, key, where, float)


def _levels(t: dict, where: str, control: str, seg: str) -> tuple[float, ...]:
    """The control levels: ``levels``, or ``currents_a`` / ``voltages_v`` matching ``control``."""
    named = {"current_a": "currents_a", "voltage_v": "voltages_v"}
    given = [k for k in ("levels", *named.values()) if k in t]
    if len(given) > 1:
        raise ManifestError(f"{where}{given[1]}: give the levels once ({' or '.join(given)})")
    key = given[0] if given else named[control]
    if key in named.values() and key != named[control]:
        raise ManifestError(f"{where}{key}: control = {quote(control)}; name them {named[control]}")
    unit = CONTROLS[control]
    top = 10.0 if unit == "A" else 1000.0
    levels = t.get(key, [])
    if not isinstance(levels, list) or not all(
        isinstance(c, (int, float)) and not isinstance(c, bool) and 0 <= c <= top for c in levels
    ):
        raise ManifestError(f"{where}{key}: expected a list of levels in {unit} (0 to {top:g})")
    if seg not in ("current_channel", "level_history") and not levels:
        raise ManifestError(f"{where}{key}: required unless segmentation = 'current_channel'")
    if seg == "level_history" and levels and (len(levels) != 2 or levels[0] >= levels[1]):
        raise ManifestError(
            f"{where}{key}: segmentation = 'level_history' takes the low and the high level "
            "the record switches between, [low, high], or none (read from the channel)"
        )
    if seg == "file" and len(levels) != 1:
        raise ManifestError(f"{where}{key}: segmentation = 'file' takes one level, the file's")
    return tuple(float(c) for c in levels)


def _limits(t: dict, key: str, where: str):
    """A declared channel range ``[low, high]`` in the file's unit, or None."""
    pair = _pair(t, key, where, "[low, high] in the file's unit", required=False)
    if pair is not None and not pair[0] < pair[1]:
        raise ManifestError(f"{where}{key}: expected [low, high] with low < high")
    return pair


def _damper_test(t: dict, k: int, root: Path, where0: str) -> DamperTest:
    where = f"{where0}damper_test[{k}]."
    known = {
        "name",
        "file",
        "format",
        "force_channel",
        "displacement_channel",
        "amplitude_mm",
        "frequency_hz",
        "excitation",
        "control",
        "force_scale",
        "force_offset",
        "force_sign",
        "force_limits",
        "displacement_scale",
        "displacement_offset",
        "displacement_limits",
        "sample_rate_hz",
        "resample_hz",
        "segmentation",
        "levels",
        "currents_a",
        "voltages_v",
        "current_channel",
        "current_scale",
        "temperature_channel",
        "schedule_s",
        "case",
        "columns",
        "matrix",
        "time_column",
        "sheet",
        "cases",
        "frequencies_hz",
        "amplitudes_mm",
    }
    _known(t, known, where)
    fmt = _choice(t, "format", where, FORMATS, "auto")
    seg = _choice(t, "segmentation", where, SEGMENTATIONS, "events")
    excitation = _choice(t, "excitation", where, EXCITATIONS, "sine")
    control = _choice(t, "control", where, tuple(CONTROLS), "current_a")
    levels = _levels(t, where, control, seg)
    schedule = t.get("schedule_s", [])
    if seg == "schedule":
        what = "one [start, end] in s per level"
        if not isinstance(schedule, list) or len(schedule) != len(levels):
            raise ManifestError(f"{where}schedule_s: expected {what}")
        schedule = [_pair({"schedule_s": w}, "schedule_s", where, what) for w in schedule]
        if not all(0 <= a < b for a, b in schedule):
            raise ManifestError(f"{where}schedule_s: expected {what}, 0 <= start < end")
    if seg in ("current_channel", "level_history") and "current_channel" not in t:
        raise ManifestError(f"{where}current_channel: required with segmentation = {quote(seg)}")
    sign = _get(t, "force_sign", where, float, False, 1.0)
    if sign not in (1.0, -1.0):
        raise ManifestError(f"{where}force_sign: must be 1 or -1")
    per_segment = _per_segment(t, where, () if seg == "level_history" else levels)
    nominal = {}
    for key in ("amplitude_mm", "frequency_hz"):
        # a steady sine is checked against its nominal stroke and frequency
        listed = {"amplitude_mm": "amplitudes_mm", "frequency_hz": "frequencies_hz"}[key]
        if key in t and per_segment[listed]:
            raise ManifestError(f"{where}{listed}: give {key} or {listed}, not both")
        needed = excitation == "sine" and not per_segment[listed]
        nominal[key] = _get(t, key, where, float, needed)
        if nominal[key] is not None and nominal[key] <= 0:
            raise ManifestError(f"{where}{key}: must be > 0")
    name = _name(t, where)
    case = _get(t, "case", where, str, False, name)
    if not case.strip():
        raise ManifestError(f"{where}case: must not be empty")
    return DamperTest(
        name=name,
        case=case,
        file=_campaign_file(t, where, root),
        format=fmt,
        columns=_columns(t, where, fmt),
        matrix=_matrix(t, where),
        time_column=_time_column(t, where, fmt),
        sheet=_sheet(t, where, fmt),
        force_channel=_get(t, "force_channel", where, str),
        displacement_channel=_get(t, "displacement_channel", where, str),
        excitation=excitation,
        control=control,
        force_scale=_positive(t, "force_scale", where, "N per file unit"),
        force_offset=_offset(t, "force_offset", where),
        force_sign=sign,
        force_limits=_limits(t, "force_limits", where),
        displacement_scale=_positive(t, "displacement_scale", where, "m per file unit"),
        displacement_offset=_offset(t, "displacement_offset", where),
        displacement_limits=_limits(t, "displacement_limits", where),
        sample_rate_hz=_positive(t, "sample_rate_hz", where, "Hz", None),
        resample_hz=_positive(t, "resample_hz", where, "Hz", None),
        segmentation=seg,
        levels=levels,
        current_channel=t.get("current_channel"),
        current_scale=_positive(t, "current_scale", where, "A per file unit"),
        temperature_channel=_get(t, "temperature_channel", where, str, False),
        schedule_s=tuple(schedule) if seg == "schedule" else (),
        **nominal,
        **per_segment,
    )


def _columns(t: dict, where: str, fmt: str) -> tuple[str, ...]:
    """``columns``: names (with units) of a file's columns when it has no line of names."""
    if "columns" not in t:
        return ()
    cols = t["columns"]
    what = 'a list of column names with units, e.g. ["time (s)", "force (N)"]'
    if not isinstance(cols, list) or not cols or not all(isinstance(c, str) for c in cols):
        raise ManifestError(f"{where}columns: expected {what}")
    if fmt == "logger_csv":
        raise ManifestError(f"{where}columns: a logger export names its own columns")
    if any(not c.strip() for c in cols):
        raise ManifestError(f"{where}columns: an empty name; expected {what}")
    return tuple(c.strip() for c in cols)


def _time_column(t: dict, where: str, fmt: str) -> str | None:
    """``time_column``: the time column of a table or MAT-file that calls it otherwise."""
    name = _get(t, "time_column", where, str, False)
    if name is not None and not name.strip():
        raise ManifestError(f"{where}time_column: must not be empty")
    if name is not None and fmt == "logger_csv":
        raise ManifestError(f"{where}time_column: a logger export is timed by its header")
    return name


def _sheet(t: dict, where: str, fmt: str) -> str | None:
    """``sheet``: which sheet of an Excel workbook holds the record."""
    name = _get(t, "sheet", where, str, False)
    if name is not None and fmt not in ("auto", "xlsx"):
        raise ManifestError(f"{where}sheet: only an Excel workbook (format = 'xlsx') has sheets")
    return name


def _matrix(t: dict, where: str) -> str | None:
    """``matrix``: which matrix of a MAT-file ``columns`` names (when it has several)."""
    name = _get(t, "matrix", where, str, False)
    if name is not None and "columns" not in t:
        raise ManifestError(f"{where}matrix: names the matrix whose `columns` you give; add them")
    if name is not None and not name.strip():
        raise ManifestError(f"{where}matrix: must not be empty")
    return name


def _per_segment(t: dict, where: str, levels: tuple[float, ...]) -> dict[str, tuple]:
    """``cases``, ``frequencies_hz``, ``amplitudes_mm``: one per segment (per level listed)."""
    out: dict[str, tuple] = {}
    for key, kind in (("cases", str), ("frequencies_hz", float), ("amplitudes_mm", float)):
        v = t.get(key, [])
        what = f"one per segment, as {len(levels)} levels are listed"
        if key in t and (not isinstance(v, list) or len(v) != len(levels) or not v):
            raise ManifestError(f"{where}{key}: expected {what}")
        if kind is str and not all(isinstance(c, str) and c.strip() for c in v):
            raise ManifestError(f"{where}{key}: expected names, {what}")
        if kind is float and not all(
            isinstance(c, (int, float)) and not isinstance(c, bool) and c > 0 for c in v
        ):
            raise ManifestError(f"{where}{key}: expected numbers > 0, {what}")
        out[key] = tuple(kind(c) for c in v)
    if (out["frequencies_hz"] or out["amplitudes_mm"]) and not out["cases"]:
        raise ManifestError(
            f"{where}cases: name each segment's case with its own stroke or frequency"
        )
    return out


def _check_cases(tests: tuple[DamperTest, ...], where: str) -> None:
    """Tests of one case must not record the same level twice, nor mix controls."""
    seen: dict[tuple[str, float], str] = {}
    controls: dict[str, str] = {}
    for t in tests:
        # a level history's two levels are one record, not two
        for k, level in enumerate(t.levels if t.segmentation != "level_history" else ()):
            case = t.nominal(k)[0]
            # a file may repeat a level of its one case (a drift check), not of its `cases`
            me = f"{t.name}#{k}" if t.cases else t.name
            other = seen.setdefault((case, round(level, 6)), me)
            if other != me:
                first = other.rsplit("#", 1)[0]
                both = (
                    f"damper_test {t.name!r}"
                    if first == t.name
                    else (f"damper_test {first!r} and {t.name!r}")
                )
                raise ManifestError(
                    f"{where}{both}: both record case {case!r} at {level:g} {t.level_unit}; "
                    "give one of them another case"
                )
            if controls.setdefault(case, t.control) != t.control:
                raise ManifestError(
                    f"{where}damper_test {t.name!r}: case {case!r} mixes current and voltage levels"
                )
    for t in tests:
        if controls.setdefault(t.case, t.control) != t.control:
            raise ManifestError(
                f"{where}damper_test {t.name!r}: case {t.case!r} mixes current and voltage levels"
            )


def _known(t: dict, known: set, where: str) -> None:
    for key in t:
        if key not in known:
            raise ManifestError(f"{where}{key}: unknown key (known: {', '.join(sorted(known))})")


def accelerometer_table(t: dict, k: int, where0: str) -> Accelerometer:
    """One ``[[accelerometer]]`` table, checked; errors start with ``where0``."""
    where = f"{where0}accelerometer[{k}]."
    _known(
        t,
        {
            "id",
            "model",
            "supply_v",
            "sensitivity_v_per_g",
            "zero_g_v",
            "calibration",
            "position_m",
            "mount_angle_deg",
            "channel_x",
            "channel_y",
            "sign_x",
            "sign_y",
            "aa_filter_hz",
        },
        where,
    )
    model = _get(t, "model", where, str)
    if model not in SENSOR_MODELS:
        raise ManifestError(
            f"{where}model: unknown sensor model {quote(model)} (known: {', '.join(SENSOR_MODELS)})"
        )
    supply = _get(t, "supply_v", where, float, False, 3.0)
    if not 2.0 <= supply <= 3.6:
        raise ManifestError(
            f"{where}supply_v: {supply:g} V is outside the ADXL325/326 supply range 2.0-3.6 V"
        )
    nominal = SENSOR_MODELS[model].sensitivity_at(supply)
    sens = _get(t, "sensitivity_v_per_g", where, float, False, nominal)
    if not 0.5 * nominal <= sens <= 2.0 * nominal:
        raise ManifestError(
            f"{where}sensitivity_v_per_g: {sens:g} V/g is not within a factor 2 of the "
            f"{model}'s {nominal:g} V/g at {supply:g} V (in V/g, not mV/g?)"
        )
    calibration = _get(
        t,
        "calibration",
        where,
        str,
        False,
        "calibrated" if "sensitivity_v_per_g" in t else "nominal",
    )
    pos = _pair(t, "position_m", where, "[l, h] in metres")
    signs = []
    for key in ("sign_x", "sign_y"):
        v = _get(t, key, where, float, False, 1.0)
        if v not in (1.0, -1.0):
            raise ManifestError(f"{where}{key}: must be 1 or -1")
        signs.append(v)
    zero = _zero_g(t, where, supply)
    aa = t.get("aa_filter_hz", 50.0)
    if aa != "none":
        aa = _get(t, "aa_filter_hz", where, float, False, 50.0)
        if aa <= 0:
            raise ManifestError(f'{where}aa_filter_hz: must be > 0 Hz or "none"')
    return Accelerometer(
        id=_name(t, where, "id"),
        model=model,
        supply_v=supply,
        sensitivity_v_per_g=sens,
        zero_g_v=zero,
        calibration=calibration,
        position_m=pos,
        mount_angle_deg=_get(t, "mount_angle_deg", where, float),
        channel_x=_get(t, "channel_x", where, str),
        channel_y=_get(t, "channel_y", where, str),
        sign_x=signs[0],
        sign_y=signs[1],
        aa_filter_hz=None if aa == "none" else aa,
    )


def _pair(table: dict, key: str, where: str, what: str, required: bool = True):
    """Two finite numbers ``[a, b]`` as a tuple of floats (None when optional and absent)."""
    if key not in table and not required:
        return None
    value = table.get(key)
    if not isinstance(value, list) or len(value) != 2:
        raise ManifestError(f"{where}{key}: expected {what}")
    return tuple(_get({key: v}, key, where, float) for v in value)


def _zero_g(t: dict, where: str, supply: float) -> tuple[float, float] | None:
    """``zero_g_v``: absent or "auto", one level for both axes, or [x, y] [V]."""
    value = t.get("zero_g_v", "auto")
    if value == "auto":
        return None
    if isinstance(value, list):
        levels = _pair(t, "zero_g_v", where, "one level or [x, y] in V")
    else:
        levels = (_get(t, "zero_g_v", where, float),) * 2
    if not all(0 < v < supply for v in levels):
        raise ManifestError(f"{where}zero_g_v: must lie between 0 V and the supply {supply:g} V")
    return levels


def _array(data: dict, key: str, where: str) -> list[dict]:
    value = data.get(key, [])
    if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
        raise ManifestError(f"{where}{key}: expected tables ([[{key}]])")
    return value


def _table(data: dict, key: str, where: str) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ManifestError(f"{where}{key}: expected a table ([{key}])")
    return value


def _logger(lg: dict, where: str) -> Logger:
    _known(lg, {"sample_rate_hz", "adc_range_v", "adc_bits"}, where)
    adc = _pair(lg, "adc_range_v", where, "[low, high] in V", required=False) or (0.0, 3.3)
    if not adc[0] < adc[1]:
        raise ManifestError(f"{where}adc_range_v: low must be below high")
    bits = lg.get("adc_bits", 16)
    if isinstance(bits, bool) or not isinstance(bits, int) or not 8 <= bits <= 32:
        raise ManifestError(f"{where}adc_bits: expected a whole number of bits, 8 to 32")
    return Logger(
        sample_rate_hz=_positive(lg, "sample_rate_hz", where, "Hz", required=True),
        adc_range_v=adc,
        adc_bits=bits,
    )


def _screen_run(t: dict, k: int, root: Path, where0: str) -> ScreenRun:
    where = f"{where0}screen_run[{k}]."
    _known(t, {"name", "file", "format", "rest_s", "motor_on_s", "motor_off_s"}, where)
    fmt = _choice(t, "format", where, FORMATS, "auto")
    rest = _pair(t, "rest_s", where, "[start, end] in s", required=False)
    if rest is not None and not 0 <= rest[0] < rest[1]:
        raise ManifestError(f"{where}rest_s: expected [start, end] in s, 0 <= start < end")
    on = _get(t, "motor_on_s", where, float, False, None)
    off = _get(t, "motor_off_s", where, float, False, None)
    if on is not None and off is not None and not 0 <= on < off:
        raise ManifestError(f"{where}motor_off_s: must come after motor_on_s (and both >= 0)")
    return ScreenRun(
        name=_name(t, where),
        file=_campaign_file(t, where, root),
        format=fmt,
        rest_s=rest,
        motor_on_s=on,
        motor_off_s=off,
    )


def _near_miss(path: Path, root: Path) -> str:
    """A hint naming the file the manifest probably means, where ``path`` is missing: one
    whose name differs only in case (a manifest written on Windows or macOS, whose file
    systems ignore case), or a compressed or decompressed copy (``run1.csv`` for
    ``run1.csv.gz`` and back); '' when there is none."""
    folder = path.parent
    if not folder.is_dir():
        return f" (no folder {folder.relative_to(root) if folder.is_relative_to(root) else folder})"
    name = path.name.lower()
    alike = {name, name.removesuffix(".gz"), f"{name}.gz"}
    near = sorted(f for f in folder.iterdir() if f.is_file() and f.name.lower() in alike)
    if not near:
        return ""
    return f" (there is {near[0].relative_to(root)}: name it as it is spelled there)"


def _machine(data: dict, root: Path, where: str) -> tuple[dict, ModelParams, Path | None]:
    """``[machine]`` (a parameter file's tables inline) or ``machine = "file.toml"``."""
    value, path = data.get("machine"), None
    if value is None:
        return {}, ModelParams(), None
    if isinstance(value, str):
        path = _campaign_file(data, where, root, key="machine")
        if not path.is_file():
            raise ManifestError(f"{where}machine: {quote(value)} does not exist")
        try:
            value = tomllib.loads(path.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ManifestError(f"{path}: not valid TOML ({exc})") from None
    if not isinstance(value, dict):
        raise ManifestError(f"{where}machine: expected a table or a parameter file's name")
    try:
        return value, params_from_dict(value), path
    except ParameterError as exc:
        raise ManifestError(f"{where}machine.{exc}") from None


def load_manifest(raw_dir: str | Path) -> Manifest:
    """Read ``RAW_DIR/campaign.toml`` and check that every file it names exists.

    Raises
    ------
    ManifestError
        One line naming the manifest and the key or file.
    """
    root = Path(raw_dir)
    path = root / "campaign.toml" if root.is_dir() else root
    root = path.parent
    if not path.is_file():
        raise ManifestError(f"{path}: no campaign manifest (campaign.toml); see docs/formats.md")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ManifestError(
            f"{path}: not UTF-8 text (byte {exc.start}); save the manifest as UTF-8"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ManifestError(f"{path}: not valid TOML ({exc})") from None
    where = f"{path}: "
    for key in data:
        if key not in (
            "campaign",
            "machine",
            "damper_test",
            "logger",
            "accelerometer",
            "screen_run",
        ):
            raise ManifestError(f"{where}{key}: unknown table")
    machine, machine_params, machine_file = _machine(data, root, where)
    camp = _table(data, "campaign", where)
    _known(camp, {"name", "description"}, f"{where}campaign.")
    for key in camp:
        _get(camp, key, f"{where}campaign.", str)
    tests = tuple(
        _damper_test(t, k, root, where) for k, t in enumerate(_array(data, "damper_test", where))
    )
    sensors = tuple(
        accelerometer_table(t, k, where) for k, t in enumerate(_array(data, "accelerometer", where))
    )
    runs = tuple(
        _screen_run(t, k, root, where) for k, t in enumerate(_array(data, "screen_run", where))
    )
    logger = None
    if "logger" in data:
        logger = _logger(_table(data, "logger", where), f"{where}logger.")
    for kind, names in (
        ("damper_test", [t.name for t in tests]),
        ("screen_run", [r.name for r in runs]),
        ("accelerometer", [s.id for s in sensors]),
    ):
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ManifestError(f"{where}{kind} names must be unique: {', '.join(sorted(dup))}")
    _check_cases(tests, where)
    missing = [
        f"{kind}[{k}].file: {t.file.relative_to(root)} does not exist{_near_miss(t.file, root)}"
        for kind, items in (("damper_test", tests), ("screen_run", runs))
        for k, t in enumerate(items)
        if not t.file.is_file()
    ]
    if missing:  # every one at once: a folder renamed or files not copied lose several
        raise ManifestError(f"{where}{'; '.join(missing)}")
    if runs and not sensors:
        raise ManifestError(f"{where}screen_run needs [[accelerometer]] entries")
    if runs and logger is None:
        raise ManifestError(f"{where}screen_run needs a [logger] table (sample_rate_hz)")
    if not tests and not runs:
        raise ManifestError(f"{where}the manifest lists no damper_test and no screen_run")
    return Manifest(
        path=path,
        root=root,
        name=str(camp.get("name", root.name)),
        description=str(camp.get("description", "")),
        damper_tests=tests,
        text=text,
        logger=logger,
        accelerometers=sensors,
        screen_runs=runs,
        machine=machine,
        machine_params=machine_params,
        machine_file=machine_file,
    )
