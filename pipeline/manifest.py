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

__all__ = ["DamperTest", "Manifest", "ManifestError", "load_manifest"]

FORMATS = ("auto", "logger_csv", "csv", "mts_text")
SEGMENTATIONS = ("events", "current_channel", "schedule")


class ManifestError(ValueError):
    """The manifest is invalid or does not match the files; one line, naming the key."""


@dataclass(frozen=True)
class DamperTest:
    """One MTS record: a file, its channels, and the current of each segment."""

    name: str
    file: Path
    format: str
    force_channel: str
    displacement_channel: str
    amplitude_mm: float
    frequency_hz: float
    force_scale: float = 1.0
    """N per file unit of the force column (1 for a column already in a force unit)."""
    force_offset: float | None = None
    """In file units; None: removed per segment (median of the steady window)."""
    force_sign: float = 1.0
    displacement_scale: float = 1.0
    """m per file unit."""
    displacement_offset: float | None = None
    sample_rate_hz: float | None = None
    segmentation: str = "events"
    currents_a: tuple[float, ...] = ()
    current_channel: str | None = None
    current_scale: float = 1.0
    schedule_s: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class Manifest:
    """A campaign: its folder, its name and what it holds."""

    path: Path
    root: Path
    name: str
    description: str
    damper_tests: tuple[DamperTest, ...] = field(default=())
    text: str = ""


def _get(table: dict, key: str, where: str, kind, required: bool = True, default=None):
    if key not in table:
        if required:
            raise ManifestError(f"{where}{key}: missing")
        return default
    value = table[key]
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ManifestError(f"{where}{key}: expected a number, got {value!r}")
        value = float(value)
        if value != value or value in (float("inf"), float("-inf")):
            raise ManifestError(f"{where}{key}: must be finite")
        return value
    if kind is str and not isinstance(value, str):
        raise ManifestError(f"{where}{key}: expected a string, got {value!r}")
    return value


def _offset(table, key, where):
    v = table.get(key, "auto")
    if v == "auto":
        return None
    return _get(table, key, where, float)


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
        "force_scale",
        "force_offset",
        "force_sign",
        "displacement_scale",
        "displacement_offset",
        "sample_rate_hz",
        "segmentation",
        "currents_a",
        "current_channel",
        "current_scale",
        "schedule_s",
    }
    for key in t:
        if key not in known:
            raise ManifestError(f"{where}{key}: unknown key (known: {', '.join(sorted(known))})")
    fmt = _get(t, "format", where, str, False, "auto")
    if fmt not in FORMATS:
        raise ManifestError(f"{where}format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    seg = _get(t, "segmentation", where, str, False, "events")
    if seg not in SEGMENTATIONS:
        raise ManifestError(f"{where}segmentation: expected one of {', '.join(SEGMENTATIONS)}")
    currents = t.get("currents_a", [])
    if not isinstance(currents, list) or not all(
        isinstance(c, (int, float)) and not isinstance(c, bool) and 0 <= c <= 10 for c in currents
    ):
        raise ManifestError(f"{where}currents_a: expected a list of currents in A (0 to 10)")
    if seg != "current_channel" and not currents:
        raise ManifestError(f"{where}currents_a: required unless segmentation = 'current_channel'")
    schedule = t.get("schedule_s", [])
    if seg == "schedule":
        if (
            not isinstance(schedule, list)
            or len(schedule) != len(currents)
            or not all(isinstance(w, list) and len(w) == 2 and w[0] < w[1] for w in schedule)
        ):
            raise ManifestError(f"{where}schedule_s: expected one [start, end] in s per current")
    if seg == "current_channel" and "current_channel" not in t:
        raise ManifestError(
            f"{where}current_channel: required with segmentation = 'current_channel'"
        )
    sign = _get(t, "force_sign", where, float, False, 1.0)
    if sign not in (1.0, -1.0):
        raise ManifestError(f"{where}force_sign: must be 1 or -1")
    for key in ("amplitude_mm", "frequency_hz"):
        if _get(t, key, where, float) <= 0:
            raise ManifestError(f"{where}{key}: must be > 0")
    rel = _get(t, "file", where, str)
    return DamperTest(
        name=_get(t, "name", where, str),
        file=root / rel,
        format=fmt,
        force_channel=_get(t, "force_channel", where, str),
        displacement_channel=_get(t, "displacement_channel", where, str),
        amplitude_mm=_get(t, "amplitude_mm", where, float),
        frequency_hz=_get(t, "frequency_hz", where, float),
        force_scale=_get(t, "force_scale", where, float, False, 1.0),
        force_offset=_offset(t, "force_offset", where),
        force_sign=sign,
        displacement_scale=_get(t, "displacement_scale", where, float, False, 1.0),
        displacement_offset=_offset(t, "displacement_offset", where),
        sample_rate_hz=_get(t, "sample_rate_hz", where, float, False, None),
        segmentation=seg,
        currents_a=tuple(float(c) for c in currents),
        current_channel=t.get("current_channel"),
        current_scale=_get(t, "current_scale", where, float, False, 1.0),
        schedule_s=tuple((float(a), float(b)) for a, b in schedule),
    )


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
    text = path.read_text(encoding="utf-8")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ManifestError(f"{path}: not valid TOML ({exc})") from None
    where = f"{path}: "
    for key in data:
        if key not in ("campaign", "damper_test", "logger", "accelerometer", "screen_run"):
            raise ManifestError(f"{where}{key}: unknown table")
    camp = data.get("campaign", {})
    tests = tuple(
        _damper_test(t, k, root, where) for k, t in enumerate(data.get("damper_test", []))
    )
    names = [t.name for t in tests]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ManifestError(f"{where}damper_test names must be unique: {', '.join(sorted(dup))}")
    for k, t in enumerate(tests):
        if not t.file.is_file():
            raise ManifestError(f"{where}damper_test[{k}].file: {t.file} does not exist")
    if not tests:
        raise ManifestError(f"{where}the manifest lists no damper_test and no screen_run")
    return Manifest(
        path=path,
        root=root,
        name=str(camp.get("name", root.name)),
        description=str(camp.get("description", "")),
        damper_tests=tests,
        text=text,
    )
