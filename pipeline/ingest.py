"""The ``ingest`` stage: raw campaign folder -> one HDF5 campaign store.

Layout of the store: ``docs/formats.md``, section "Campaign store". The write is
atomic, and re-ingesting unchanged inputs with the same vscreen version and code leaves
the store untouched (the fingerprint of manifest, inputs, version and the source's
digest matches).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import h5py

from vscreen.model.errors import quote
from vscreen.model.records import JsonRecord
from vscreen.pipeline.damper import DamperRecord, DamperTestSummary, process_damper_test
from vscreen.pipeline.h5store import (
    StoreError,
    code_digest,
    content_digest,
    file_sha256,
    h5_key,
    open_existing,
    store_lock,
    vscreen_version,
    write_dataset,
    write_store,
)
from vscreen.pipeline.manifest import Manifest, ManifestError, load_manifest
from vscreen.pipeline.paramfile import dumps
from vscreen.pipeline.rawio import (
    TEMPERATURE_UNIT,
    RawFormatError,
    is_temperature_unit,
    known_unit,
)
from vscreen.pipeline.screenrun import (
    TIME_DOMAIN,
    RunSummary,
    ScreenRecord,
    process_screen_run,
)

__all__ = ["IngestResult", "run_ingest"]


@dataclass(frozen=True)
class IngestResult(JsonRecord):
    """What ``vscreen ingest`` did; the processed records (with arrays) stay out of the JSON."""

    store: Path
    campaign: str
    """The manifest's campaign name."""
    unchanged: bool
    """The store already held exactly these inputs: nothing was rewritten."""
    runs: tuple[RunSummary, ...]
    damper_tests: tuple[DamperTestSummary, ...]
    warnings: tuple[str, ...]
    inputs: dict[str, str] = field(default_factory=dict)
    """SHA-256 of the manifest and every raw file, by path relative to the campaign folder."""
    skipped: dict[str, str] = field(default_factory=dict)
    """With ``--skip-bad``: each refused record's name and why it was refused."""
    replaced: dict[str, list[str]] = field(default_factory=dict)
    """A campaign store of other inputs rewritten: the campaign folder's files that
    ``changed``, were ``added`` or ``removed`` since its ingest, the vscreen version
    that wrote it if another (``written_by``), the stages' results it held that
    described the old data (``results_removed``: ``identification/damper``,
    ``validation``, …) and those whose data is the same and were carried over
    (``results_kept``). Empty for a new or unchanged store."""
    manifest: Manifest | None = field(default=None, metadata={"json": False})
    damper_records: tuple[DamperRecord, ...] = field(default=(), metadata={"json": False})
    screen_records: tuple[ScreenRecord, ...] = field(default=(), metadata={"json": False})

    def replaced_in_words(self) -> str:
        """``replaced`` as one sentence ('' when nothing was replaced)."""
        r = self.replaced
        why = [f"{', '.join(r[k])} {k}" for k in ("changed", "added", "removed") if k in r]
        if "written_by" in r:
            why.append(f"written by vscreen {r['written_by'][0] or '(unknown)'}")
        if not why:
            return ""
        text = f"rewritten: {'; '.join(why)} since its last ingest"
        if "results_kept" in r:
            text += f"; kept {', '.join(r['results_kept'])}, whose data did not change"
        if "results_removed" in r:
            text += (
                f"; removed {', '.join(r['results_removed'])}, computed from the old data:"
                " run those stages again"
            )
        return text


def _fingerprint(manifest: Manifest, inputs: dict[str, str]) -> str:
    h = hashlib.sha256()
    h.update(manifest.text.encode())
    h.update(json.dumps(inputs, sort_keys=True).encode())
    h.update(vscreen_version().encode())
    h.update(code_digest().encode())
    return h.hexdigest()


def _write_damper(h5: h5py.File, rec: DamperRecord, root: Path) -> None:
    t = rec.test
    g = h5.require_group("damper_tests").create_group(h5_key(t.name))
    g.attrs.update(
        file=str(t.file.relative_to(root)),
        case=t.case,
        # when the logger says the record began (ISO, '' if not known): records of
        # other sessions may differ by the fluid's temperature
        started_at=rec.raw.header.get("Started", ""),
        amplitude_mm=math.nan if t.amplitude_mm is None else t.amplitude_mm,
        frequency_hz=math.nan if t.frequency_hz is None else t.frequency_hz,
        excitation=t.excitation,
        control=t.control,
        level_unit=t.level_unit,
        sample_rate_hz=rec.fs,
        force_channel=t.force_channel,
        displacement_channel=t.displacement_channel,
        force_scale=t.force_scale,
        force_sign=t.force_sign,
        displacement_scale=t.displacement_scale,
        segmentation=t.segmentation,
        velocity_method=(
            "Savitzky-Golay derivative, cubic (window per segment); quintic over 7 samples "
            "where a period has fewer than 16"
        ),
        warnings_json=json.dumps(list(rec.warnings)),
    )
    raw = g.create_group("raw")
    write_dataset(raw, "time", rec.raw.time, "s", "sample times from the file")
    for name, col in rec.raw.columns.items():
        unit = "V" if rec.raw.in_volts(name) else ""
        if is_temperature_unit(rec.raw.units.get(name, "")):
            unit = TEMPERATURE_UNIT
        what = "converted to SI when the file gave a unit (a temperature to degC)"
        if name in rec.raw.unusable:
            what = f"no channel may use it: {rec.raw.why_unusable(name)}"
            if not known_unit(rec.raw.units.get(name, "")):
                unit = rec.raw.units[name]  # not converted
        write_dataset(raw, h5_key(name), col, unit or "SI", f"column {name!r} as read ({what})")
    raw.attrs["events_json"] = json.dumps(rec.raw.events)
    for k, s in enumerate(rec.segments):
        sg = g.create_group(f"segments/{k:02d}")
        sg.attrs.update(
            level=s.level,
            level_unit=t.level_unit,
            **({"current_a": s.level} if t.control == "current_a" else {}),
            row_start=s.index[0],
            row_stop=s.index[1],
            amplitude_m=s.amplitude_m,
            frequency_hz=s.frequency_hz,
            force_amplitude_n=s.force_amplitude_n,
            displacement_offset_m=s.displacement_offset_m,
            force_offset_n=s.force_offset_n,
            frequency_range_hz=s.frequency_range_hz,
            period_samples=s.period_samples,
            savgol_window=s.savgol_window,
            case=s.case,
        )
        write_dataset(sg, "time", s.time, "s", "from the start of the steady window")
        write_dataset(sg, "displacement", s.displacement, "m", "piston, offset removed")
        write_dataset(sg, "velocity", s.velocity, "m/s", "piston, Savitzky-Golay derivative")
        write_dataset(sg, "force", s.force, "N", "damper force, offset removed, sign per manifest")
        if s.temperature_c is not None:
            sg.attrs.update(temperature_c=s.temperature_c)
            sg.attrs["temperature_range_c"] = s.temperature_range_c
        if s.level_series is not None:
            sg.attrs.update(level_history=True, level_low=s.level_range[0])
            sg.attrs["level_high"] = s.level_range[1]
            write_dataset(
                sg, "level", s.level_series, t.level_unit, "commanded control level, as read"
            )


def _screen_sink(h5: h5py.File, run_name: str):
    """Write a screen run's raw table and sensor signals as they are produced."""
    g = h5.require_group("screen_runs").create_group(h5_key(run_name))

    def sink(kind, item):
        if kind == "raw":
            raw = g.create_group("raw")
            write_dataset(raw, "time", item.time, "s", "sample times from the file")
            for name, col in item.columns.items():
                write_dataset(raw, h5_key(name), col, "V", f"logger channel {name!r} as read")
            return
        s = item.sensor
        sgr = g.create_group(f"sensors/{h5_key(s.id)}")
        sgr.attrs.update(
            model=s.model,
            position_m=s.position_m,
            mount_angle_deg=s.mount_angle_deg,
            sensitivity_v_per_g=s.sensitivity_v_per_g,
            calibration=s.calibration,
            zero_g_x_v=item.zero_v[0],
            zero_g_y_v=item.zero_v[1],
            channel_x=s.channel_x,
            channel_y=s.channel_y,
            aa_filter_hz=s.aa_filter_hz or 0.0,
            impulsive_events=item.spikes.size,
            impulsive_events_s=item.spikes,
        )
        write_dataset(sgr, "acc_x", item.acc[0], "m/s^2", "horizontal, gravity removed")
        write_dataset(sgr, "acc_z", item.acc[1], "m/s^2", "vertical, gravity removed")
        write_dataset(sgr, "x", item.disp[0], "m", "horizontal displacement, Eq. (8), 4 Hz")
        write_dataset(sgr, "z", item.disp[1], "m", "vertical displacement, Eq. (8), 4 Hz")

    return g, sink


def _write_screen(g: h5py.Group, rec: ScreenRecord, root: Path) -> None:
    s = rec.summary
    g.attrs.update(
        file=str(rec.run.file.relative_to(root)),
        sample_rate_hz=rec.fs,
        summary_json=json.dumps(s.to_json()),
        filters_time_domain=TIME_DOMAIN.describe(),
        filters_trajectory=rec.trajectory.describe(),
        warnings_json=json.dumps(list(rec.warnings)),
        # the manifest's motor times (NaN: not declared), for the identification
        motor_on_s=math.nan if rec.run.motor_on_s is None else rec.run.motor_on_s,
        motor_off_s=math.nan if rec.run.motor_off_s is None else rec.run.motor_off_s,
    )
    a = g.create_group("averaged")
    write_dataset(a, "acc_x", rec.acc_a[0], "m/s^2", "mean of the sensors, low-pass 50 Hz")
    write_dataset(a, "acc_z", rec.acc_a[1], "m/s^2", "mean of the sensors, low-pass 50 Hz")
    write_dataset(a, "x_a", rec.disp_a[0], "m", "x at (l_a, h_a), Eq. (8) with 4 Hz high-pass")
    write_dataset(a, "z_a", rec.disp_a[1], "m", "z at (l_a, h_a), Eq. (8) with 4 Hz high-pass")
    # named for the paper's 18 Hz; a screen slower than 19.2 Hz: lower, as its description says
    hp = f"trajectory signal, {rec.trajectory.highpass_hz:g} Hz high-pass"
    write_dataset(a, "x_a_18hz", rec.traj_a[0], "m", hp)
    write_dataset(a, "z_a_18hz", rec.traj_a[1], "m", hp)
    p = g.create_group("phi_s")
    write_dataset(
        p, "rigid_fit", rec.phi_rigid, "rad", "least-squares rigid-body fit, all sensors, both axes"
    )
    write_dataset(p, "eq10", rec.phi_eq10, "rad", "Eq. (10) as printed (extreme sensors)")


def _inputs(manifest: Manifest) -> dict[str, str]:
    """SHA-256 of the manifest and of every file it names, by path in the campaign folder."""
    files = {manifest.path} | {t.file for t in manifest.damper_tests}
    files |= {r.file for r in manifest.screen_runs}
    files |= {manifest.machine_file} - {None}
    return {str(p.relative_to(manifest.root)): file_sha256(p) for p in sorted(files)}


RESULT_GROUPS = ("identification", "prediction", "validation")
"""The stages' groups of a campaign store: they describe the data they were computed
from, so a re-ingest of other data does not carry them over."""

STAGE_DATA = {
    "damper": (("damper_tests",), ()),
    "screen": (("screen_runs",), ("machine_toml", "machine_given_json")),
}
"""Per kind of record, the store's groups and root attributes its stages read
(:func:`content_digest`)."""

RESULT_DATA = {
    "identification/damper": ("damper",),
    "prediction/damper": ("damper",),
    "identification/screen": ("screen",),
    "validation": ("damper", "screen"),
}
"""The data each stage's result was computed from: a re-ingest by the same vscreen
build that leaves it the same keeps the result (a screen log edited does not cost the
damper fit); any other result group goes."""


def _data_digests(h5: h5py.File) -> dict[str, str]:
    return {kind: content_digest(h5, *where) for kind, where in STAGE_DATA.items()}


def _carry_results(store: Path, h5: h5py.File, new: dict[str, str], replaced) -> None:
    """Copy into the new store ``h5`` (whose :func:`_data_digests` are ``new``) the old
    store's results whose data is unchanged, moving their names in ``replaced`` from
    ``results_removed`` to ``results_kept``."""
    results = replaced.get("results_removed", [])
    if not results or "written_by" in replaced:
        return
    with h5py.File(store, "r") as old:
        before = json.loads(old.attrs.get("data_digest_json", "{}"))
        kept = [
            r
            for r in results
            if r in RESULT_DATA and all(before.get(k) == new[k] for k in RESULT_DATA[r])
        ]
        for r in kept:
            parent, _, name = r.rpartition("/")
            old.copy(old[r], h5.require_group(parent) if parent else h5, name=name)
    removed = [r for r in results if r not in kept]
    replaced.pop("results_removed")
    replaced.update({k: v for k, v in (("results_kept", kept), ("results_removed", removed)) if v})


def _replaced(store: Path, inputs: dict[str, str]) -> dict[str, list[str]]:
    """What a rewrite of the campaign store at ``store`` replaces (``IngestResult.replaced``)."""
    if not store.exists():
        return {}
    try:
        with h5py.File(store, "r") as h5:
            if h5.attrs.get("kind") != "campaign":
                return {}
            old = json.loads(h5.attrs.get("inputs_json", "{}"))
            version = str(h5.attrs.get("vscreen_version", ""))
            code = str(h5.attrs.get("vscreen_code", ""))
            results = []
            for top in RESULT_GROUPS:
                if top in h5:
                    # validation is one stage; identification and prediction one per target
                    parts = list(h5[top]) if top != "validation" else []
                    results += [f"{top}/{p}" for p in parts] or [top]
    except (OSError, ValueError):  # damaged (replaced with --force): nothing to list
        return {}
    out = {
        "changed": sorted(k for k in inputs if k in old and old[k] != inputs[k]),
        "added": sorted(k for k in inputs if k not in old),
        "removed": sorted(k for k in old if k not in inputs),
        "written_by": (
            [version]
            if version != vscreen_version()
            else [f"{version} (another build of it)"]
            if code != code_digest()
            else []
        ),
        "results_removed": results,
    }
    return {k: v for k, v in out.items() if v}


def _existing_fingerprint(store: Path, force: bool) -> str | None:
    """The fingerprint of the campaign store at ``store``; None when there is none.

    Anything else at that path (another HDF5 file, a damaged store) is only
    replaced with ``force``.
    """
    try:
        existing = open_existing(store, remedy="--force replaces it")
    except StoreError:
        if force:
            return None
        raise
    if existing is None:
        return None
    with existing:
        kind = existing.attrs.get("kind")
        if kind != "campaign" and not force:
            raise StoreError(
                f"{store}: not a vscreen campaign store (kind = {quote(kind)}); "
                "choose another --store, or --force to replace it"
            )
        return existing.attrs.get("fingerprint")


def run_ingest(
    raw_dir: str | Path,
    store: str | Path | None = None,
    command: str = "",
    force: bool = False,
    skip_bad: bool = False,
) -> IngestResult:
    """Read and check a raw campaign folder and write its HDF5 store.

    Parameters
    ----------
    raw_dir : folder holding ``campaign.toml`` and the raw files
    store : HDF5 file to write; ``campaign.h5`` in the current folder by default
    force : replace a file at ``store`` that is not a campaign store (or is damaged)
    skip_bad : ingest the records that pass and record the refused ones (by default
        every refusal is reported, then the ingest fails and the store is unchanged)

    Raises
    ------
    ManifestError, RawFormatError, StoreError, FileNotFoundError
        One line each, naming the file and line, channel or key.
    """
    manifest = load_manifest(raw_dir)
    store = Path(store) if store else Path("campaign.h5")
    with store_lock(store):
        inputs = _inputs(manifest)
        fingerprint = _fingerprint(manifest, inputs)
        same = _existing_fingerprint(store, force) == fingerprint
        replaced = {} if same else _replaced(store, inputs)
        if same:
            records, screens, skipped = _process(manifest, None, skip_bad)
            warnings = _warnings(manifest, records, screens, skipped)
        else:
            with write_store(store) as h5:
                records, screens, skipped = _process(manifest, h5, skip_bad)
                warnings = _warnings(manifest, records, screens, skipped)
                h5.attrs.update(
                    kind="campaign",
                    campaign=manifest.name,
                    description=manifest.description,
                    vscreen_version=vscreen_version(),
                    vscreen_code=code_digest(),
                    created_utc=datetime.now(timezone.utc).isoformat(timespec="seconds"),
                    command=command,
                    manifest_toml=manifest.text,
                    manifest_sha256=hashlib.sha256(manifest.text.encode()).hexdigest(),
                    inputs_json=json.dumps(inputs),
                    # where they were, so that later stages can tell they changed since
                    campaign_dir=str(manifest.root.resolve()),
                    warnings_json=json.dumps(warnings),
                    fingerprint=fingerprint,
                    machine_toml=dumps(manifest.machine_params),
                    machine_given_json=json.dumps(manifest.machine),
                    skipped_json=json.dumps(skipped),
                    data_digest_json=json.dumps(digests := _data_digests(h5)),
                )
                _carry_results(store, h5, digests, replaced)
    return IngestResult(
        store=store,
        campaign=manifest.name,
        unchanged=same,
        runs=tuple(r.summary for r in screens),
        damper_tests=tuple(r.summary(manifest.root) for r in records),
        warnings=tuple(warnings),
        inputs=inputs,
        skipped=skipped,
        replaced=replaced,
        manifest=manifest,
        damper_records=records,
        screen_records=screens,
    )


def _unlisted(manifest: Manifest) -> list[str]:
    """Files beside the manifest's data files, of their kind (suffix), that it does not
    name: a record added to the folder and not to the manifest is not ingested, and the
    user is told rather than left to miss it. Other folders (an authors' own
    preprocessed copy, a twin's truth) are not looked at."""
    listed = {t.file for t in manifest.damper_tests} | {r.file for r in manifest.screen_runs}
    kinds = {"".join(f.suffixes).lower() for f in listed}
    beside = {f for d in {f.parent for f in listed} for f in d.iterdir() if f.is_file()}
    return [
        f"{f.relative_to(manifest.root)}: beside the campaign's records but not in "
        f"{manifest.path.name}: not ingested (add an entry for it, or move it)"
        for f in sorted(beside - listed)
        if "".join(f.suffixes).lower() in kinds and not f.name.startswith(".")
    ]


def _warnings(manifest: Manifest, records, screens, skipped: dict[str, str]) -> list[str]:
    return (
        manifest.machine_warnings()
        + _unlisted(manifest)
        + [w for r in records + screens for w in r.warnings]
        + [f"skipped {name} (--skip-bad): {why}" for name, why in skipped.items()]
    )


def _attempt(name: str, refused: dict[str, Exception], work):
    """Run ``work()``; a refusal of this one record is kept, not raised."""
    try:
        return work()
    except (RawFormatError, ManifestError, FileNotFoundError) as exc:
        refused[name] = exc
        return None


def _process(manifest: Manifest, h5: h5py.File | None, skip_bad: bool = False):
    """Every damper test and screen run, written to ``h5`` when given.

    Every record is checked before any refusal is raised, so one bad file does
    not hide the others; with ``skip_bad`` the refused ones are left out and
    returned by name with the reason.
    """
    refused: dict[str, Exception] = {}
    recs = []
    for t in manifest.damper_tests:
        rec = _attempt(f"damper_test {t.name!r}", refused, lambda t=t: process_damper_test(t))
        if rec is not None:
            recs.append(rec)
            if h5 is not None:
                _write_damper(h5, rec, manifest.root)
    scr = []
    for r in manifest.screen_runs:
        if h5 is None:
            group, sink = None, lambda *_: None
        else:
            group, sink = _screen_sink(h5, r.name)
        rec = _attempt(
            f"screen_run {r.name!r}",
            refused,
            lambda r=r, sink=sink: process_screen_run(r, manifest, sink=sink),
        )
        if rec is None:
            if group is not None:
                del h5[group.name]
            continue
        scr.append(rec)
        if group is not None:
            _write_screen(group, rec, manifest.root)
    if refused and not skip_bad:
        if len(refused) == 1:
            raise next(iter(refused.values()))
        lines = "\n".join(f"  {k}: {e}" for k, e in refused.items())
        total = len(manifest.damper_tests) + len(manifest.screen_runs)
        # the first refusal's kind, so a caller catching it sees what it expects
        raise type(next(iter(refused.values())))(
            f"{manifest.path}: {len(refused)} of {total} records refused (--skip-bad ingests "
            f"the others):\n{lines}"
        )
    if not recs and not scr:
        raise RawFormatError(f"{manifest.path}: every record was refused; nothing to ingest")
    return tuple(recs), tuple(scr), {k: str(e) for k, e in refused.items()}
