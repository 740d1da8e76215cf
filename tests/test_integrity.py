"""Store integrity and bad input: nothing stale, nothing outside, nothing lost (issue 11).

Each numbered problem of docs/formats.md "What is checked" has a test here that
fails on the code before its fix.
"""

from __future__ import annotations

import builtins
import dataclasses
import errno
import gzip
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from vscreen.model.errors import ResourceError, SimulationError, VscreenError
from vscreen.model.simulator import Scenario, simulate
from vscreen.pipeline.h5store import (
    StoreError,
    current_warnings,
    inputs_changed,
    open_campaign,
    read_record,
    read_state,
    rewrite_group,
)
from vscreen.pipeline.ingest import run_ingest
from vscreen.pipeline.manifest import ManifestError
from vscreen.pipeline.paramfile import params_from_dict
from vscreen.pipeline.rawio import RawFormatError

ROOT = Path(__file__).resolve().parents[1]
MTS = ROOT / "sample_data" / "mts_utfsm"
TWIN = ROOT / "sample_data" / "twin"
_CLI = "import sys; from vscreen.cli.main import app; sys.argv[0] = 'vscreen'; app()"


def _cli(*args: str) -> subprocess.CompletedProcess:
    """``vscreen ARGS`` in a fresh interpreter, as a user runs it."""
    return subprocess.run([sys.executable, "-c", _CLI, *args], capture_output=True, text=True)


LOGGER_ROW = re.compile(r"(?m)^(\s+(\d+),\s+[^,]+,\s+)([-0-9.]+)(,\s+)([-0-9.]+)")


def _mts(tmp_path: Path, edit_file=None, edit_manifest=None, one_test: bool = True) -> Path:
    """The real UTFSM campaign (only its small 2 mm record by default), edited as text."""
    root = tmp_path / "mts"
    skip = ("preprocessed", "ME5mm3Hz.txt", "ME10mm2Hz.txt") if one_test else ("preprocessed",)
    shutil.copytree(MTS, root, ignore=shutil.ignore_patterns(*skip))
    m = root / "campaign.toml"
    text = m.read_text()
    if one_test:
        text = text.split('[[damper_test]]\nname = "5mm_3Hz"')[0]
    m.write_text(edit_manifest(text) if edit_manifest else text)
    if edit_file:
        f = root / "raw" / "ME2mm5Hz.txt"
        f.write_text(edit_file(f.read_text()))
    return root


def _set_value(text: str, row: int, value: str, column: int = 0) -> str:
    """Logger CSV text with CHANNEL<column> of sample number ``row`` replaced."""

    def sub(m):
        if int(m.group(2)) != row:
            return m.group(0)
        parts = [m.group(1), m.group(3), m.group(4), m.group(5)]
        parts[1 + 2 * column] = value
        return "".join(parts)

    return LOGGER_ROW.sub(sub, text)


# -- 1. every raw file and the manifest are fingerprinted ----------------------------


def _edit_screen_sample(path: Path) -> None:
    """A gzipped screen log with its sample 100's first channel set to 1.2345 V."""
    text = gzip.decompress(path.read_bytes()).decode()
    text = re.sub(r"(?m)^(\s+100,[^,]+,\s+)[0-9.]+", r"\g<1>1.2345", text, count=1)
    path.write_bytes(gzip.compress(text.encode()))


def test_edited_screen_file_is_ingested_again(tmp_path, twin1):
    root = twin1(tmp_path)
    store = tmp_path / "c.h5"
    first = run_ingest(root, store)
    assert set(first.inputs) == {"campaign.toml", "screen/run1.csv.gz"}
    _edit_screen_sample(root / "screen" / "run1.csv.gz")
    second = run_ingest(root, store)
    assert not second.unchanged
    assert second.inputs["screen/run1.csv.gz"] != first.inputs["screen/run1.csv.gz"]
    with h5py.File(store, "r") as h5:
        assert h5["screen_runs/run1/raw/CHANNEL0"][99] == pytest.approx(1.2345)


def test_manifest_comment_edit_changes_the_fingerprint(tmp_path):
    root = _mts(tmp_path)
    store = tmp_path / "c.h5"
    run_ingest(root, store)
    m = root / "campaign.toml"
    m.write_text(m.read_text() + "\n# calibrated again 2026-12-01\n")
    assert not run_ingest(root, store).unchanged
    assert run_ingest(root, store).unchanged


def test_a_reingest_of_edited_files_says_which_and_what_results_it_removed(tmp_path):
    from vscreen.pipeline.identify import identify_damper
    from vscreen.reports.html import write_report

    root = _mts(tmp_path)
    store = tmp_path / "c.h5"
    assert run_ingest(root, store).replaced == {}  # a new store replaces nothing
    identify_damper(store)
    f = root / "raw" / "ME2mm5Hz.txt"
    f.write_text(LOGGER_ROW.sub(r"\g<1>0.0300\4\5", f.read_text(), count=1))
    again = run_ingest(root, store)
    assert again.replaced == {
        "changed": ["raw/ME2mm5Hz.txt"],
        "results_removed": ["identification/damper"],
    }
    words = again.replaced_in_words()
    assert "raw/ME2mm5Hz.txt changed" in words and "run those stages again" in words
    with h5py.File(store, "r") as h5:
        assert "identification" not in h5
    rep = write_report(store, tmp_path / "r.html")
    assert "no damper model fitted to them" in rep.warnings["report"][0]
    assert run_ingest(root, store).replaced == {}  # unchanged now


def test_a_reingest_keeps_the_results_whose_data_did_not_change(tmp_path, twin1):
    """An edited screen log costs the screen's results, not the damper fit; an edited
    damper record costs the damper fit and the validation built on it."""
    from vscreen.pipeline.identify import DamperIdentification, identify_damper

    def with_damper(d):
        d["damper_test"] = tomllib.loads((TWIN / "campaign.toml").read_text())["damper_test"][:1]

    root = twin1(tmp_path, with_damper)
    shutil.copytree(TWIN / "damper", root / "damper")
    store = tmp_path / "c.h5"
    run_ingest(root, store)
    fit = identify_damper(store)
    with rewrite_group(store, "identification/screen", fit, "a screen fit"):
        pass  # stands for the screen's fit: only whether it is kept is looked at
    with rewrite_group(store, "validation", fit, "a validation"):
        pass
    with h5py.File(store, "r") as h5:
        damper_json = h5["identification/damper"].attrs["json"]

    _edit_screen_sample(root / "screen" / "run1.csv.gz")
    again = run_ingest(root, store)
    assert again.replaced == {
        "changed": ["screen/run1.csv.gz"],
        "results_kept": ["identification/damper"],
        "results_removed": ["identification/screen", "validation"],
    }
    assert "kept identification/damper, whose data did not change" in again.replaced_in_words()
    with h5py.File(store, "r") as h5:
        # byte for byte: a prediction made with it elsewhere stays current
        assert h5["identification/damper"].attrs["json"] == damper_json
        assert "identification/screen" not in h5 and "validation" not in h5

    m = root / "campaign.toml"
    m.write_text(m.read_text() + "\n# a comment: the same data\n")
    assert any("campaign.toml changed" in w for w in identify_damper(store).warnings)
    assert run_ingest(root, store).replaced["results_kept"] == ["identification/damper"]
    # kept byte for byte, its warning of the edit is outdated by the ingest it asked
    # for: the report (which needs a validation here) leaves it out
    with open_campaign(store) as h5:
        kept = read_record(h5, "identification/damper", DamperIdentification).warnings
        assert any("campaign.toml changed" in w for w in kept)
        assert not any("changed after" in w for w in current_warnings(kept, inputs_changed(h5)))

    f = root / "damper" / "15mm_1p5Hz.txt"
    lines = f.read_text().splitlines(keepends=True)
    row = next(i for i, line in enumerate(lines) if i > 20 and line[:1].strip().isdigit())
    cells = lines[row].split("\t")
    cells[2] = f"{float(cells[2]) + 1e-4:.6f}"  # 0.1 N in a force column in kN
    lines[row] = "\t".join(cells)
    f.write_text("".join(lines))
    last = run_ingest(root, store)
    assert last.replaced["results_removed"] == ["identification/damper"]
    assert "results_kept" not in last.replaced
    with h5py.File(store, "r") as h5:
        assert "identification" not in h5


def test_stages_on_a_store_whose_files_changed_since_ingest_say_so(tmp_path):
    from vscreen.pipeline.identify import identify_damper
    from vscreen.pipeline.predict import predict_damper
    from vscreen.reports.html import write_report

    root = _mts(tmp_path)
    store = tmp_path / "c.h5"
    run_ingest(root, store)
    assert not any("changed after" in w for w in identify_damper(store).warnings)
    f = root / "raw" / "ME2mm5Hz.txt"
    original = f.read_bytes()
    f.write_text(LOGGER_ROW.sub(r"\g<1>0.0300\4\5", original.decode(), count=1))
    stale = f"(raw/ME2mm5Hz.txt changed, in {root.resolve()}): these results are of the data"
    assert any(stale in w for w in identify_damper(store).warnings)
    assert any(stale in w for w in predict_damper(store, store).warnings)
    rep = write_report(store, tmp_path / "r.html").warnings
    assert "report" not in rep  # said once, by the identification that saw the edit
    assert any(stale in w for w in rep["identify damper"])
    with h5py.File(store, "r+") as h5:  # as if identified before the edit
        h5["identification/damper"].attrs["json"] = (
            h5["identification/damper"].attrs["json"].replace("changed after", "CHANGED AFTER")
        )
    rep = write_report(store, tmp_path / "r.html").warnings
    assert any(stale in w for w in rep["report"])
    f.write_bytes(original)  # the edit reverted: the prediction's warning is outdated
    out = write_report(store, tmp_path / "r.html")
    assert not any("changed after" in w for ws in out.warnings.values() for w in ws)
    assert "changed after" not in (tmp_path / "r.html").read_text()
    (root / "campaign.toml").unlink()
    assert any("campaign.toml removed" in w for w in identify_damper(store).warnings)
    shutil.rmtree(root)  # moved or deleted: nothing to compare with, no warning
    assert not any("changed after" in w for w in identify_damper(store).warnings)


def _spreadsheet_saved(text: str, sep: str) -> str:
    """A logger export opened in a spreadsheet and saved as CSV again: every line padded
    to five cells, stamps shown to the minute, and in a European locale ';' between
    cells and decimal commas."""
    from datetime import datetime

    out = []
    for i, line in enumerate(text.splitlines()):
        cells = [c.strip() for c in line.split(",")]
        if i >= 7:
            d = datetime.strptime(cells[1], "%m/%d/%Y %I:%M:%S.%f %p")
            cells[1] = f"{d.month}/{d.day}/{d.year} {d.hour}:{d.minute:02d}"
        if sep == ";":
            cells = [c.replace(".", ",") for c in cells]
        out.append(sep.join(cells + [""] * (5 - len(cells))))
    return "\n".join(out) + "\n"


@pytest.mark.parametrize("sep", [",", ";"])
def test_a_logger_export_saved_again_by_a_spreadsheet_reads_the_same(tmp_path, sep):
    first = run_ingest(_mts(tmp_path / "a"), tmp_path / "a.h5")
    again = run_ingest(
        _mts(tmp_path / "b", lambda t: _spreadsheet_saved(t, sep)), tmp_path / "b.h5"
    )
    (a,), (b,) = first.damper_records, again.damper_records
    np.testing.assert_array_equal(a.raw.time, b.raw.time)
    for name in a.raw.columns:
        np.testing.assert_array_equal(a.raw.columns[name], b.raw.columns[name])
    assert [e for _, e in a.raw.events] == [e for _, e in b.raw.events]
    assert b.raw.header["Started"] == "2022-04-29T12:11:00"  # the day still known


def test_every_missing_file_is_named_at_once_with_the_file_meant(tmp_path):
    root = _mts(tmp_path, one_test=False)
    (root / "raw" / "ME5mm3Hz.txt").rename(root / "raw" / "me5mm3hz.txt")  # case, as on Windows
    (root / "raw" / "ME2mm5Hz.txt").unlink()
    with pytest.raises(ManifestError) as err:
        run_ingest(root, tmp_path / "c.h5")
    assert str(err.value).endswith(
        "damper_test[0].file: raw/ME2mm5Hz.txt does not exist; damper_test[1].file: "
        "raw/ME5mm3Hz.txt does not exist (there is raw/me5mm3hz.txt: name it as it is "
        "spelled there)"
    )


def test_a_prediction_from_a_model_identified_again_since_is_called_stale(tmp_path):
    from vscreen.pipeline.identify import identify_damper
    from vscreen.pipeline.predict import predict_damper
    from vscreen.reports.html import write_report

    model, test = tmp_path / "m.h5", tmp_path / "t.h5"
    run_ingest(_mts(tmp_path / "a"), model)
    run_ingest(_mts(tmp_path / "b"), test)
    identify_damper(model)
    predict_damper(model, test)
    assert "report" not in write_report(test, tmp_path / "r.html").warnings
    identify_damper(model, model="eq11tanh")
    (w,) = write_report(test, tmp_path / "r.html").warnings["report"]
    assert w.startswith(f"the damper model of {model.resolve()} has changed since this")
    model.unlink()  # gone: nothing to compare with
    assert "report" not in write_report(test, tmp_path / "r.html").warnings


def test_a_record_beside_the_listed_ones_but_not_in_the_manifest_is_named(tmp_path):
    root = _mts(tmp_path)
    (root / "raw" / "ME2mm5Hz copy.txt").write_bytes((root / "raw" / "ME2mm5Hz.txt").read_bytes())
    (root / "raw" / "notes.md").write_text("not a record")
    (root / "preprocessed").mkdir()
    (root / "preprocessed" / "2mm5Hz0A.txt").write_text("0 0 0 0\n")
    res = run_ingest(root, tmp_path / "c.h5")
    unlisted = [w for w in res.warnings if "not in campaign.toml" in w]
    assert unlisted == [
        "raw/ME2mm5Hz copy.txt: beside the campaign's records but not in campaign.toml: "
        "not ingested (add an entry for it, or move it)"
    ]
    with h5py.File(tmp_path / "c.h5", "r") as h5:
        assert unlisted[0] in json.loads(h5.attrs["warnings_json"])


# -- 2. files stay inside the campaign folder; messages quote short tokens -----------


@pytest.mark.parametrize("kind", ["dotdot", "absolute", "symlink"])
def test_files_outside_the_campaign_folder_are_refused(tmp_path, kind):
    outside = tmp_path / "other" / "x.txt"
    outside.parent.mkdir()
    shutil.copy(MTS / "raw" / "ME2mm5Hz.txt", outside)
    root = _mts(tmp_path)
    if kind == "dotdot":
        target = "../other/x.txt"
    elif kind == "absolute":
        target = str(outside)
    else:
        (root / "raw" / "link.txt").symlink_to(outside)
        target = "raw/link.txt"
    m = root / "campaign.toml"
    m.write_text(m.read_text().replace('file = "raw/ME2mm5Hz.txt"', f'file = "{target}"'))
    with pytest.raises(ManifestError, match=r"damper_test\[0\]\.file: .* lies outside"):
        run_ingest(root, tmp_path / "c.h5")
    assert not (tmp_path / "c.h5").exists()


def test_a_bad_value_is_quoted_short(tmp_path):
    secret = "SECRET-" * 20
    root = _mts(tmp_path, lambda t: _set_value(t, 500, secret))
    with pytest.raises(RawFormatError, match="line 507: 'CHANNEL0' is not a number") as err:
        run_ingest(root, tmp_path / "c.h5")
    assert "SECRET-SECRET-SE'" in str(err.value) and secret[:20] not in str(err.value)


# -- 3. ingest replaces only a campaign store, unless --force -----------------------


def test_a_non_campaign_store_is_not_replaced(tmp_path):
    store = tmp_path / "sim.h5"
    with h5py.File(store, "w") as h5:
        h5.attrs["kind"] = "simulation"
    before = store.read_bytes()
    with pytest.raises(StoreError, match="not a vscreen campaign store.*--force"):
        run_ingest(_mts(tmp_path), store)
    assert store.read_bytes() == before
    assert run_ingest(_mts(tmp_path / "b"), store, force=True).campaign == "mts-utfsm"


def test_a_damaged_store_is_replaced_only_with_force(tmp_path):
    store = tmp_path / "c.h5"
    store.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)
    with pytest.raises(StoreError, match="damaged, not readable HDF5; --force replaces it"):
        run_ingest(_mts(tmp_path), store)
    run_ingest(_mts(tmp_path / "b"), store, force=True)


# -- 4. one writer at a time; results of replaced data are not written --------------


def test_a_second_writer_gets_a_clear_error(tmp_path):
    store = tmp_path / "c.h5"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time\n"
            "from vscreen.pipeline.h5store import store_lock\n"
            "with store_lock(sys.argv[1]):\n"
            "    print('locked', flush=True)\n"
            "    time.sleep(60)\n",
            str(store),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(StoreError, match="another vscreen command is writing this store"):
            run_ingest(_mts(tmp_path), store)
    finally:
        holder.kill()
        holder.wait()
    run_ingest(_mts(tmp_path / "b"), store)  # the OS dropped the dead holder's lock


@dataclasses.dataclass(frozen=True)
class _Result:
    warnings: tuple = ()

    def to_json(self):
        return {"warnings": list(self.warnings)}


def test_results_of_data_replaced_meanwhile_are_refused(tmp_path):
    root = _mts(tmp_path)
    store = tmp_path / "c.h5"
    run_ingest(root, store)
    read = read_state(store)
    m = root / "campaign.toml"
    m.write_text(m.read_text().replace('name = "mts-utfsm"', 'name = "mts-utfsm-2"'))
    run_ingest(root, store)  # another command re-ingests while a stage computes
    before = store.read_bytes()
    with pytest.raises(StoreError, match=r"changed the store while this one ran \(fingerprint\)"):
        with rewrite_group(store, "identification/damper", _Result(), "", read):
            pass
    assert store.read_bytes() == before
    with rewrite_group(store, "identification/damper", _Result(), "", read_state(store)):
        pass


def test_validation_refuses_an_identification_replaced_meanwhile(tmp_path):
    root = _mts(tmp_path)
    store = tmp_path / "c.h5"
    run_ingest(root, store)
    groups = ("identification/damper",)
    with rewrite_group(store, groups[0], _Result(), "first"):
        pass
    read = read_state(store, groups)
    with rewrite_group(store, groups[0], _Result(("refit",)), "second"):
        pass
    with pytest.raises(StoreError, match=r"\(identification/damper\)"):
        with rewrite_group(store, "validation", _Result(), "", read):
            pass


# -- 5. outliers and infinities --------------------------------------------------------


def test_one_outlier_is_repaired_with_a_warning(tmp_path):
    clean = run_ingest(_mts(tmp_path / "a"), tmp_path / "a.h5")
    res = run_ingest(_mts(tmp_path / "b", lambda t: _set_value(t, 900, "1e30")), tmp_path / "b.h5")
    assert any("CHANNEL0" in w and "outlier" in w and "907" in w for w in res.warnings)
    for a, b in zip(clean.damper_records[0].segments, res.damper_records[0].segments, strict=True):
        assert b.force_amplitude_n == pytest.approx(a.force_amplitude_n, rel=1e-3)
        assert np.abs(b.force).max() < 2 * np.abs(a.force).max()


def test_many_outliers_are_refused(tmp_path):
    def spoil(text):
        for row in range(1000, 1100, 4):
            text = _set_value(text, row, "-4e12")
        return text

    with pytest.raises(RawFormatError, match="CHANNEL0' has 25 .*outlier.* too many to repair"):
        run_ingest(_mts(tmp_path, spoil), tmp_path / "c.h5")


@pytest.mark.parametrize("value", ["inf", "-inf", "nan"])
def test_infinity_is_treated_like_nan(tmp_path, value):
    res = run_ingest(_mts(tmp_path, lambda t: _set_value(t, 900, value, 1)), tmp_path / "c.h5")
    assert any("CHANNEL1" in w and "NaN or infinite" in w for w in res.warnings)
    assert all(np.isfinite(s.displacement).all() for s in res.damper_records[0].segments)


# -- 6. nonsense calibration ------------------------------------------------------------


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("force_scale = 980.665", "force_scale = 0", r"force_scale: must be > 0 \[N per"),
        ("force_scale = 980.665", "force_scale = -980.665", "force_sign = -1"),
        ("displacement_scale = 0.010", "displacement_scale = -0.01", "displacement_scale"),
        ("sample_rate_hz = 200", "sample_rate_hz = 0", "sample_rate_hz: must be > 0"),
        # 10 mm/V written as 10 m/V: the stroke comes out at 1.6 m
        (
            "displacement_scale = 0.010",
            "displacement_scale = 10",
            r"0 A segment: amplitude 1.64e\+03 mm, 821 times the manifest's 2 mm: a unit "
            r"error: fix displacement_scale \(now 10 m per file unit; 0.0122 would give 2 mm\)",
        ),
        ("amplitude_mm = 2.0", "amplitude_mm = 20", "0.0821 times the manifest's 20 mm"),
    ],
)
def test_nonsense_damper_calibration_is_refused(tmp_path, old, new, message):
    root = _mts(tmp_path, edit_manifest=lambda t: t.replace(old, new, 1))
    with pytest.raises(ManifestError, match=message):
        run_ingest(root, tmp_path / "c.h5")


def test_a_header_rate_that_disagrees_with_the_interval_is_refused(tmp_path):
    root = _mts(tmp_path, lambda t: t.replace("Sampling Rate:  200", "Sampling Rate:  250", 1))
    with pytest.raises(RawFormatError, match="Sampling Rate 250 Hz disagrees with its Sampling"):
        run_ingest(root, tmp_path / "c.h5")


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda s: s.update(sensitivity_v_per_g=57.0), r"sensitivity_v_per_g: 57 V/g .*mV/g"),
        (lambda s: s.update(sensitivity_v_per_g=-0.057), "sensitivity_v_per_g"),
        (lambda s: s.update(zero_g_v=0.0), "zero_g_v: must lie between 0 V and the supply"),
        (lambda s: s.update(zero_g_v=[1.5, 1.5, 1.5]), "zero_g_v: expected one level or"),
    ],
)
def test_nonsense_sensor_calibration_is_refused(tmp_path, edit, message, twin1):
    root = twin1(tmp_path, lambda d: edit(d["accelerometer"][0]))
    with pytest.raises(ManifestError, match=r"accelerometer\[0\]\." + message):
        run_ingest(root, tmp_path / "c.h5")


# -- 7. disk full, temp files -----------------------------------------------------------


class _SmallDisk:
    """A raw file that fails with ENOSPC once ``budget`` bytes are written."""

    def __init__(self, path, mode, budget):
        self._f = builtins.open(path, mode, buffering=0)
        self._left = budget

    def write(self, data):
        if len(data) > self._left:
            raise OSError(errno.ENOSPC, "No space left on device")
        self._left -= len(data)
        return self._f.write(data)

    def __getattr__(self, name):
        return getattr(self._f, name)


def _small_disk(monkeypatch, budget):
    import vscreen.pipeline.h5store as h5store

    def fake_open(path, mode="r", buffering=-1, **kw):
        if "+" in mode:  # the store being written
            return _SmallDisk(path, mode, budget)
        return builtins.open(path, mode, buffering, **kw)

    monkeypatch.setattr(h5store, "open", fake_open, raising=False)


@pytest.mark.parametrize("budget", [0, 5_000, 100_000])
def test_disk_full_during_ingest_is_one_line_and_keeps_the_store(tmp_path, monkeypatch, budget):
    store = tmp_path / "c.h5"
    run_ingest(_mts(tmp_path), store)
    before = store.read_bytes()
    root = _mts(tmp_path / "b", edit_manifest=lambda t: t + "\n# changed\n")
    _small_disk(monkeypatch, budget)
    with pytest.raises(StoreError, match=r"no space left on the disk of .* MB free"):
        run_ingest(root, store)
    monkeypatch.undo()
    assert store.read_bytes() == before
    assert not list(tmp_path.glob(".c.h5.*tmp"))


def test_disk_full_during_a_stage_is_one_line_and_keeps_the_store(tmp_path, monkeypatch):
    store = tmp_path / "c.h5"
    run_ingest(_mts(tmp_path), store)
    before = store.read_bytes()
    _small_disk(monkeypatch, 1_000)
    with pytest.raises(StoreError, match="no space left on the disk"):
        with rewrite_group(store, "identification/damper", _Result(), "") as g:
            g.create_dataset("x", data=np.arange(100_000.0))
    monkeypatch.undo()
    assert store.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".c.h5")) == [
        ".c.h5.lock"
    ]


@pytest.mark.skipif(sys.platform != "linux" or os.geteuid() != 0, reason="needs mount (root)")
def test_a_really_full_disk_does_not_crash(tmp_path):
    """HDF5 writing to a full disk crashed the interpreter (exit 139) before stores were
    built in memory."""
    disk = tmp_path / "disk"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=100k", "tmpfs", str(disk)]).returncode:
        pytest.skip("cannot mount a tmpfs here")
    try:
        p = _cli("ingest", str(_mts(tmp_path)), "--store", str(disk / "c.h5"))
        assert p.returncode == 2, p.stderr[-2000:]
        assert "Traceback" not in p.stderr
        assert "no space left on the disk" in p.stderr.splitlines()[-1]
        assert [x.name for x in disk.iterdir()] == [".c.h5.lock"]
    finally:
        subprocess.run(["umount", str(disk)])


def test_stale_temp_files_of_killed_runs_are_cleaned(tmp_path):
    store = tmp_path / "c.h5"
    stale = [tmp_path / ".c.h5.x1y2z3.tmp", tmp_path / ".c.h5.rewrite.tmp"]
    other = tmp_path / ".other.h5.abc.tmp"
    for p in stale + [other]:
        p.write_bytes(b"partial")
    run_ingest(_mts(tmp_path), store)
    assert not any(p.exists() for p in stale) and other.exists()


def test_an_error_inside_a_rewrite_leaves_no_temp_file(tmp_path):
    store = tmp_path / "c.h5"
    run_ingest(_mts(tmp_path), store)
    before = store.read_bytes()
    with pytest.raises(RuntimeError):
        with rewrite_group(store, "identification/damper", _Result(), ""):
            raise RuntimeError("stage failed")
    assert store.read_bytes() == before
    assert not list(tmp_path.glob(".c.h5.*tmp"))


# -- 8. a truncated store says so ----------------------------------------------------------


def test_a_truncated_store_is_called_truncated(tmp_path):
    store = tmp_path / "c.h5"
    run_ingest(_mts(tmp_path), store)
    store.write_bytes(store.read_bytes()[: store.stat().st_size // 2])
    with pytest.raises(StoreError, match="truncated") as err:
        with open_campaign(store):
            pass
    assert "lock" not in str(err.value)


def test_a_store_missing_an_attribute_is_one_error(tmp_path):
    store = tmp_path / "c.h5"
    run_ingest(_mts(tmp_path), store)
    with h5py.File(store, "a") as h5:
        del h5["damper_tests/2mm_5Hz"].attrs["sample_rate_hz"]
    from vscreen.pipeline.identify import identify_damper

    with pytest.raises(StoreError, match="lacks what this stage reads.*sample_rate_hz"):
        identify_damper(store)


# -- 9. sensor mounting --------------------------------------------------------------------


def test_a_wrong_mount_angle_is_found(tmp_path, twin1):
    root = twin1(tmp_path, lambda d: d["accelerometer"][1].update(mount_angle_deg=-18.0))
    with pytest.raises(ManifestError) as err:
        run_ingest(root, tmp_path / "c.h5")
    msg = str(err.value)
    assert "accelerometer[1].mount_angle_deg" in msg and "'S2'" in msg
    found = float(re.search(r"looks like ([-0-9.]+) deg", msg).group(1))
    assert found == pytest.approx(18.3, abs=1.5)  # the twin's S2 is at 18.28 deg


@pytest.mark.parametrize("what", ["swap", "sign"])
def test_swapped_or_reversed_axes_are_found(tmp_path, what, twin1):
    def edit(d):
        s = d["accelerometer"][2]
        if what == "swap":
            s["channel_x"], s["channel_y"] = s["channel_y"], s["channel_x"]
        else:
            s["sign_y"] = -1

    with pytest.raises(ManifestError, match=r"accelerometer\[2\]: .*'S3' .*mirror image"):
        run_ingest(twin1(tmp_path, edit), tmp_path / "c.h5")


def test_the_right_mounting_passes_and_is_recorded(tmp_path, twin1):
    res = run_ingest(twin1(tmp_path, calibrated=True), tmp_path / "c.h5")
    dev = res.runs[0].mounting_deviation_deg
    assert set(dev) == {"S1", "S2", "S3", "S4"}
    assert max(abs(v) for v in dev.values()) < 1.0
    # the sensors' true sensitivities given: each reads what the others measure
    assert all(abs(v - 1) < 0.03 for v in res.runs[0].sensor_gain.values())


def test_all_sensors_turned_the_same_way_are_found_by_calibrated_gravity(tmp_path, twin1):
    def flip(d):
        for s in d["accelerometer"]:
            s["mount_angle_deg"] = -18.0

    with pytest.raises(ManifestError, match=r"gravity at rest puts sensor 'S1' at 18\.\d deg"):
        run_ingest(twin1(tmp_path, flip, calibrated=True), tmp_path / "c.h5")


# -- listed messages: one line naming file, line or key ----------------------------------


def _header_only(text):
    return "".join(text.splitlines(True)[:7])


@pytest.mark.parametrize(
    ("file_edit", "manifest_edit", "error", "message"),
    [
        (_header_only, None, RawFormatError, "fewer than two data rows after the header"),
        (
            lambda t: t.replace("Header Size:  7", "Header Size:  70", 1),
            None,
            RawFormatError,
            "'Header Size: 70' is not a line count",
        ),
        (
            lambda t: t.replace("Header Size:  7", "Header Size:  seven", 1),
            None,
            RawFormatError,
            "'Header Size: seven' is not a line count",
        ),
        (
            lambda t: t.replace("Header Size:  7", "Header Size:  6", 1),
            None,
            RawFormatError,
            "expected the column names",
        ),
        (
            lambda t: re.sub(r"(?m)^(\s+500,.*)$", r"\1, 7, 8", t, count=1),
            None,
            RawFormatError,
            "line 507: 6 fields, the header names 5",
        ),
        (
            lambda t: re.sub(r"(?m)^(\s+\d+,[^,]+, )[-0-9.]+", r"\g<1>0.0000", t),
            None,
            RawFormatError,
            "'CHANNEL0' is constant at 0 over the whole file: no signal",
        ),
        (
            lambda t: t[:300000],  # a copy cut short mid-line, in the fourth level
            None,
            ManifestError,
            "4 segments between DAQ events, the manifest lists 5 levels .header says Sample "
            "Count 7420, the file has \\d+ rows: is the file cut short",
        ),
        (None, lambda t: t.replace('name = "2mm_5Hz"', 'name = ""'), ManifestError, "name: empty"),
        (
            None,
            lambda t: t.replace(
                'segmentation = "events"', 'segmentation = "schedule"\nschedule_s = "x"', 1
            ),
            ManifestError,
            "schedule_s: expected one",
        ),
        (
            None,
            lambda t: t.replace('name = "mts-utfsm"', 'name = "mts-utfsm"\nnmae = 3'),
            ManifestError,
            "campaign.nmae: unknown key",
        ),
        (
            None,
            lambda t: t.replace('name = "mts-utfsm"', "name = 3"),
            ManifestError,
            "campaign.name: expected a string, got 3$",
        ),
        (
            None,
            lambda t: re.sub(r"\[campaign\]\nname = .*\ndescription = .*\n", "campaign = 5\n", t),
            ManifestError,
            "campaign: expected a table",
        ),
    ],
)
def test_damper_campaign_messages(tmp_path, file_edit, manifest_edit, error, message):
    root = _mts(tmp_path, file_edit, manifest_edit)
    with pytest.raises(error, match=message) as err:
        run_ingest(root, tmp_path / "c.h5")
    assert "\n" not in str(err.value)


def test_a_non_utf8_manifest(tmp_path):
    root = _mts(tmp_path)
    m = root / "campaign.toml"
    m.write_bytes(m.read_bytes().replace(b"Real", b"R\xe9al"))
    with pytest.raises(ManifestError, match=r"campaign.toml: not UTF-8 text \(byte \d+\)"):
        run_ingest(root, tmp_path / "c.h5")


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["screen_run"][0].update(rest_s=["a", "b"]), "rest_s: expected a number"),
        (lambda d: d["screen_run"][0].update(rest_s=[0.3, 0.1]), "rest_s: expected .start, end"),
        (lambda d: d["logger"].update(adc_bits="x"), "logger.adc_bits: expected a whole number"),
        (lambda d: d["logger"].update(adc_range_v=[3.3, 0]), "adc_range_v: low must be below"),
        (
            lambda d: d["accelerometer"][0].update(position_m=[float("nan"), 0.3]),
            r"accelerometer\[0\].position_m: must be finite",
        ),
        (
            lambda d: d["screen_run"][0].update(motor_off_s=2200.0),
            r"screen_run\[0\].motor_off_s: 2200 s is past the end of run1.csv.gz",
        ),
        (
            lambda d: d["screen_run"][0].update(motor_on_s=30.0, motor_off_s=20.0),
            "motor_off_s: must come after motor_on_s",
        ),
        (lambda d: d["accelerometer"][0].update(id=""), r"accelerometer\[0\].id: empty"),
    ],
)
def test_screen_campaign_messages(tmp_path, edit, message, twin1):
    with pytest.raises(ManifestError, match=message) as err:
        run_ingest(twin1(tmp_path, edit), tmp_path / "c.h5")
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("damage", ["truncate", "crc"])
def test_a_damaged_gzip_file_names_the_file(tmp_path, damage, twin1):
    root = twin1(tmp_path)
    f = root / "screen" / "run1.csv.gz"
    data = bytearray(f.read_bytes())
    if damage == "truncate":
        data = data[: len(data) // 2]
    else:
        data[-6] ^= 0xFF  # the CRC-32 in the gzip trailer
    f.write_bytes(bytes(data))
    with pytest.raises(RawFormatError, match=r"run1.csv.gz: damaged gzip file \("):
        run_ingest(root, tmp_path / "c.h5")


def test_a_simulation_too_long_for_memory_is_refused_with_the_figure():
    with pytest.raises(ResourceError, match=r"would hold [\d,]+ samples \([\d.e+]+ GB\)"):
        simulate(None, Scenario(kind="nominal", t_nominal=1e7))


@pytest.mark.parametrize("change", [{"c_xs": 1e12}, {"k_sx": 1e15}])
def test_a_diverging_simulation_is_one_error(change):
    params = params_from_dict({"screen": change})
    with pytest.raises(SimulationError, match="diverged at t = "):
        simulate(params, Scenario(kind="nominal", t_nominal=1.0, t_preroll=1.0))


def test_figure_text_with_dollars_is_literal(tmp_path):
    """A damper test named like matplotlib math must not break the report's figures."""
    from vscreen.reports.figures import all_figures, damper_overlays

    name = "a$\\x$b"
    with h5py.File(tmp_path / "f.h5", "w", driver="core", backing_store=False) as h5:
        lg = h5.create_group("identification/damper/1A")
        lg.attrs["current_a"] = 1.0
        seg = h5.create_group(f"damper_tests/{name}/segments/00")
        seg.attrs["current_a"] = 1.0
        t = np.linspace(0, 1, 200)
        for key in ("displacement", "velocity", "force"):
            seg[key] = np.sin(2 * np.pi * t)
        lg[f"{name}_model_force"] = np.sin(2 * np.pi * t)
        with pytest.raises(ValueError):  # what matplotlib does with it as math
            damper_overlays(h5)
        figures = all_figures(h5)
    assert [f.key for f in figures] == ["fig14_16"]


# -- fuzz: never a crash, never a store changed by a failed run ---------------------------

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def _mutate(data: bytes, op: str, pos: float, junk: bytes) -> bytes:
    k = int(pos * len(data))
    if op == "cut":
        return data[:k]
    if op == "insert":
        return data[:k] + junk + data[k:]
    if op == "flip":
        b = bytearray(data)
        for j, x in enumerate(junk[:8]):
            b[(k + 97 * j) % len(b)] ^= x | 1
        return bytes(b)
    # swap two columns of every data row (a mis-wired logger)
    lines = data.split(b"\n")
    out = []
    for line in lines:
        f = line.split(b",")
        if len(f) >= 4 and f[0].strip().isdigit():
            f[2], f[3] = f[3], f[2]
        out.append(b",".join(f))
    return b"\n".join(out)


def _mutating(target: str, op: str, pos: float, junk: bytes):
    """A ``mutate(root)`` that applies :func:`_mutate` to the campaign's file ``target``."""

    def mutate(root: Path) -> None:
        f = root / target
        f.write_bytes(_mutate(f.read_bytes(), op, pos, junk))

    return mutate


def _good_store(root: Path) -> tuple[Path, Path]:
    """A campaign folder and the store of its clean ingest, beside it."""
    store = root.parent / "good.h5"
    run_ingest(root, store)
    return root, store


def _ingest_mutated(good: tuple[Path, Path], work: Path, mutate) -> None:
    """Ingest a copy of ``good``'s campaign, ``mutate(root)`` applied, over a copy of its
    store: success records its warnings, failure is one line and leaves the store as it
    was; no temporary file stays either way."""
    src_root, good_store = good
    root = work / src_root.name
    shutil.copytree(src_root, root)
    mutate(root)
    store = work / "c.h5"
    shutil.copy(good_store, store)
    before = store.read_bytes()
    try:
        res = run_ingest(root, store)
    except (VscreenError, OSError) as exc:  # what the CLI prints as one line, exit 2
        assert "\n" not in str(exc).strip(), str(exc)
        assert store.read_bytes() == before
    else:  # exit 0: the warnings are recorded in the store
        with open_campaign(store) as h5:
            assert json.loads(h5.attrs["warnings_json"]) == list(res.warnings)
        assert all("\n" not in w for w in res.warnings)
    assert not list(work.glob(".c.h5.*tmp"))


def _fuzz(examples: int):
    return settings(
        max_examples=examples,
        deadline=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture],
        derandomize=True,
    )


_MUTATION = {
    "op": st.sampled_from(["cut", "insert", "flip", "swap"]),
    "pos": st.floats(0.0, 1.0),
    "junk": st.binary(min_size=1, max_size=40),
}


@pytest.fixture(scope="module")
def fuzz_base(tmp_path_factory):
    return _good_store(_mts(tmp_path_factory.mktemp("fuzz")))


@_fuzz(40)
@given(target=st.sampled_from(["campaign.toml", "raw/ME2mm5Hz.txt"]), **_MUTATION)
def test_fuzzed_campaigns_fail_cleanly_or_ingest(
    fuzz_base, tmp_path_factory, target, op, pos, junk
):
    _ingest_mutated(fuzz_base, tmp_path_factory.mktemp("case"), _mutating(target, op, pos, junk))


@pytest.fixture(scope="module")
def fuzz_screen(tmp_path_factory, twin1):
    return _good_store(twin1(tmp_path_factory.mktemp("fuzz-screen")))


@pytest.mark.slow
@_fuzz(12)
@given(packed=st.booleans(), **_MUTATION)
def test_fuzzed_screen_runs_fail_cleanly_or_ingest(
    fuzz_screen, tmp_path_factory, op, pos, junk, packed
):
    """Mutations of the logger export itself (its text), or of its gzip bytes."""

    def mutate(root):
        f = root / "screen" / "run1.csv.gz"
        if packed:
            f.write_bytes(_mutate(f.read_bytes(), op, pos, junk))
        else:
            f.write_bytes(gzip.compress(_mutate(gzip.decompress(f.read_bytes()), op, pos, junk)))

    _ingest_mutated(fuzz_screen, tmp_path_factory.mktemp("case"), mutate)


def test_fuzzed_campaigns_through_the_cli_print_one_line(tmp_path):
    """The same failure classes, end to end: exit 2, one line, no traceback."""
    root = _mts(tmp_path)
    f = root / "raw" / "ME2mm5Hz.txt"
    f.write_bytes(_mutate(f.read_bytes(), "insert", 0.5, b"\xff\xfe junk,,,\n"))
    p = _cli("ingest", str(root), "--store", str(tmp_path / "c.h5"))
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.strip().splitlines()[-1].startswith("error: ")


# -- fault injection: SIGKILL at random moments --------------------------------------------


def _children(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (Linux /proc; empty elsewhere)."""
    out = []
    for d in Path("/proc").glob("[0-9]*"):
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            out.append(int(d.name))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("stage", ["ingest", "identify"])
def test_killed_runs_leave_the_store_intact_and_are_cleaned_up(tmp_path, stage):
    root = _mts(tmp_path, one_test=False)
    store = tmp_path / "c.h5"
    run_ingest(_mts(tmp_path / "first"), store)  # a previous, different store
    before = store.read_bytes()
    if stage == "ingest":
        args = ["ingest", str(root), "--store", str(store)]
    else:
        args = ["identify", "--target", "damper", "--store", str(store)]
    rng = np.random.default_rng(11)
    for delay in rng.uniform(0.3, 4.0, size=4):
        p = subprocess.Popen([sys.executable, "-c", _CLI, *args], stderr=subprocess.DEVNULL)
        time.sleep(delay)
        if p.poll() is not None:
            break  # it finished before the kill; the store is then the new one
        children = _children(p.pid)
        p.kill()
        p.wait()
        # its worker processes go with it (they would wait on a dead parent forever)
        deadline = time.monotonic() + 5.0
        while any(Path(f"/proc/{c}").exists() for c in children) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [c for c in children if Path(f"/proc/{c}").exists()], children
        now = store.read_bytes()
        if now != before:  # killed after the rename: then it is the whole new store
            with open_campaign(store) as h5:
                assert h5.attrs["fingerprint"] and (stage == "ingest" or "identification" in h5)
            before = now
    leftovers = list(tmp_path.glob(".c.h5.*tmp"))
    done = _cli(*args)
    assert done.returncode == 0, done.stderr[-2000:]
    assert not list(tmp_path.glob(".c.h5.*tmp")), leftovers
    with open_campaign(store) as h5:
        assert stage == "ingest" or "identification/damper" in h5


@pytest.fixture(scope="module")
def heldout_base(tmp_path_factory):
    root = tmp_path_factory.mktemp("heldout") / "heldout"
    shutil.copytree(ROOT / "sample_data" / "mts_utfsm_heldout", root)
    return _good_store(root)


@_fuzz(30)
@given(
    target=st.sampled_from(["raw/25mm0x25Hz1A.txt", "raw/15Hz0A.csv", "campaign.toml"]),
    **_MUTATION,
)
def test_fuzzed_headerless_and_plain_csv_fail_cleanly_or_ingest(
    heldout_base, tmp_path_factory, target, op, pos, junk
):
    _ingest_mutated(heldout_base, tmp_path_factory.mktemp("case"), _mutating(target, op, pos, junk))


@pytest.mark.parametrize(
    ("sensor", "declared", "reads", "like"),
    [(1, "ADXL326", r"3\.\d+", "an ADXL325 gives 174 mV/g"), (0, "ADXL325", r"0\.3\d+", "57 mV/g")],
)
def test_a_sensor_declared_as_the_other_model_is_found(
    tmp_path, twin1, sensor, declared, reads, like
):
    """An ADXL325 (174 mV/g) declared as an ADXL326 (57 mV/g) reads its motion three
    times over: the other three sensors agree on a rigid riddle without it."""
    root = twin1(tmp_path, lambda d: d["accelerometer"][sensor].update(model=declared))
    with pytest.raises(ManifestError) as err:
        run_ingest(root, tmp_path / "c.h5")
    msg = str(err.value)
    assert re.search(
        rf"accelerometer\[{sensor}\]: in run 'run1' sensor 'S{sensor + 1}' reads {reads} times "
        "the motion the other sensors measure at its position",
        msg,
    ), msg
    assert like in msg and msg.endswith("check model, supply_v and sensitivity_v_per_g")


def test_a_sensitivity_a_quarter_off_is_warned_of_and_every_gain_recorded(tmp_path, twin1):
    def edit(d):
        # without its zero-g levels, whose gravity at rest would show it too
        d["accelerometer"][2].pop("zero_g_v")
        d["accelerometer"][2]["sensitivity_v_per_g"] *= 0.75

    res = run_ingest(twin1(tmp_path, edit, calibrated=True), tmp_path / "c.h5")
    (said,) = [w for w in res.warnings if "times the motion" in w]
    assert "run1: in run 'run1' sensor 'S3' reads 1.3" in said
    assert said.endswith("(its sensitivity_v_per_g): check its calibration and mounting")
    assert res.runs[0].sensor_gain["S3"] == pytest.approx(1 / 0.75, rel=0.03)
