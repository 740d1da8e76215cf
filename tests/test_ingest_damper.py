"""Ingest of MTS damper records: the real UTFSM files, the store, and bad input."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from vscreen.model.signals import amplitude
from vscreen.pipeline.h5store import StoreError, file_sha256
from vscreen.pipeline.ingest import run_ingest
from vscreen.pipeline.manifest import ManifestError
from vscreen.pipeline.rawio import RawFormatError, read_raw

SAMPLE = Path(__file__).resolve().parents[1] / "sample_data" / "mts_utfsm"
CURRENTS = [0.0, 0.25, 0.5, 0.75, 1.0]
TAGS = {0.0: "0A", 0.25: "0x25A", 0.5: "0x5A", 0.75: "0x75A", 1.0: "1A"}


@pytest.fixture(scope="module")
def real(tmp_path_factory):
    store = tmp_path_factory.mktemp("store") / "campaign.h5"
    return run_ingest(SAMPLE, store)


def test_real_files_five_segments_with_their_currents(real):
    assert [r.test.name for r in real.damper_records] == ["2mm_5Hz", "5mm_3Hz", "10mm_2Hz"]
    for rec in real.damper_records:
        assert [s.level for s in rec.segments] == CURRENTS
        for s in rec.segments:
            assert s.frequency_hz == pytest.approx(rec.test.frequency_hz, rel=0.05)


@pytest.mark.parametrize(("test", "prefix"), [(0, "2mm5Hz"), (1, "5mm3Hz")])
def test_real_force_amplitude_matches_authors_segmentation(real, test, prefix):
    rec = real.damper_records[test]
    for s in rec.segments:
        d = np.loadtxt(SAMPLE / "preprocessed" / f"{prefix}{TAGS[s.level]}.txt")
        period = int(round(rec.fs / s.frequency_hz))
        theirs = amplitude(d[:, 3], period)
        assert s.force_amplitude_n == pytest.approx(theirs, rel=0.02), s.level
        assert 1e3 * s.amplitude_m == pytest.approx(amplitude(d[:, 1], period), rel=0.02)


def test_store_contents(real):
    with h5py.File(real.store, "r") as h5:
        assert h5.attrs["kind"] == "campaign"
        inputs = json.loads(h5.attrs["inputs_json"])
        assert inputs["raw/ME2mm5Hz.txt"] == file_sha256(SAMPLE / "raw" / "ME2mm5Hz.txt")
        seg = h5["damper_tests/5mm_3Hz/segments/04"]
        assert seg.attrs["current_a"] == 1.0
        assert seg["force"].attrs["unit"] == "N" and seg["force"].fletcher32
        assert h5["damper_tests/2mm_5Hz/raw/CHANNEL0"].attrs["unit"] == "V"
        assert "Savitzky-Golay" in h5["damper_tests/2mm_5Hz"].attrs["velocity_method"]
        # the logger's Date/Time of the first row: the 2 mm test is from another session
        assert h5["damper_tests/2mm_5Hz"].attrs["started_at"] == "2022-04-29T12:11:14"
        assert h5["damper_tests/10mm_2Hz"].attrs["started_at"] == "2022-05-13T17:00:29"


def test_records_of_other_days_are_named_in_a_warning(real):
    from vscreen.pipeline.identify import record_days, sessions_warning

    days = record_days(real.store)
    assert days == {"2mm_5Hz": "2022-04-29", "5mm_3Hz": "2022-05-13", "10mm_2Hz": "2022-05-13"}
    w = sessions_warning(days)
    assert "2 days (2022-04-29: 2mm_5Hz; 2022-05-13: 10mm_2Hz, 5mm_3Hz)" in w
    assert sessions_warning({"a": "2022-05-13", "b": "2022-05-13"}) is None


def _campaign(tmp_path, edit=None, manifest_edit=None):
    """A copy of the real campaign with one raw file edited as text."""
    root = tmp_path / "raw"
    shutil.copytree(SAMPLE, root, ignore=shutil.ignore_patterns("preprocessed"))
    f = root / "raw" / "ME2mm5Hz.txt"
    if edit:
        lines = f.read_text().splitlines(keepends=True)
        f.write_text("".join(edit(lines)))
    if manifest_edit:
        m = root / "campaign.toml"
        m.write_text(manifest_edit(m.read_text()))
    return root


def test_idempotent_and_atomic(tmp_path, monkeypatch):
    root = _campaign(tmp_path)
    store = tmp_path / "c.h5"
    first = run_ingest(root, store)
    before = store.read_bytes()
    second = run_ingest(root, store)
    assert not first.unchanged and second.unchanged
    assert store.read_bytes() == before
    # a killed write leaves the previous store as it was, and no temp file
    (root / "campaign.toml").write_text((root / "campaign.toml").read_text() + "\n# edited\n")
    import vscreen.pipeline.ingest as ing

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(ing, "_write_damper", boom)
    with pytest.raises(KeyboardInterrupt):
        run_ingest(root, store)
    assert store.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_a_store_of_another_build_of_the_same_version_is_rewritten(tmp_path, monkeypatch):
    """A development install keeps its version string while its code changes: the store
    an older build wrote is ingested again, not kept with that build's results."""
    import vscreen.pipeline.ingest as ing

    root = _campaign(tmp_path)
    store = tmp_path / "c.h5"
    run_ingest(root, store)
    with h5py.File(store, "r") as h5:
        assert h5.attrs["vscreen_code"] == ing.code_digest()
    monkeypatch.setattr(ing, "code_digest", lambda: "0" * 64)
    again = run_ingest(root, store)
    assert not again.unchanged
    assert again.replaced["written_by"] == [f"{ing.vscreen_version()} (another build of it)"]
    assert "another build of it" in again.replaced_in_words()
    assert run_ingest(root, store).unchanged


def test_raw_files_untouched(tmp_path):
    root = _campaign(tmp_path)
    files = sorted((root / "raw").iterdir())
    for f in files:
        f.chmod(0o444)
    sums = [file_sha256(f) for f in files]
    run_ingest(root, tmp_path / "c.h5")
    assert [file_sha256(f) for f in files] == sums


def test_truncated_last_line_is_a_recorded_warning(tmp_path):
    def cut(lines):
        lines[-1] = lines[-1][: lines[-1].index(",", 40) + 4]  # "... 0.0" of "0.0778"
        return lines

    res = run_ingest(_campaign(tmp_path, cut), tmp_path / "c.h5")
    assert any("truncated" in w and "line 7427" in w for w in res.warnings)
    with h5py.File(tmp_path / "c.h5", "r") as h5:
        assert "truncated" in h5.attrs["warnings_json"]


def _nan_rows(lines):
    for k in (3000, 3001):
        parts = lines[k].split(",")
        parts[2] = " nan"
        lines[k] = ",".join(parts)
    return lines


def test_a_few_nan_samples_are_interpolated_with_a_warning(tmp_path):
    res = run_ingest(_campaign(tmp_path, _nan_rows), tmp_path / "c.h5")
    assert any("NaN" in w and "3001" in w for w in res.warnings)


def test_many_nan_samples_are_an_error(tmp_path):
    def many(lines):
        for k in range(3000, 3020):
            parts = lines[k].split(",")
            parts[2] = " nan"
            lines[k] = ",".join(parts)
        return lines

    with pytest.raises(RawFormatError, match="line 3001.*CHANNEL0.*NaN"):
        run_ingest(_campaign(tmp_path, many), tmp_path / "c.h5")


def test_non_monotonic_time_names_the_line(tmp_path):
    def swap(lines):
        lines[100], lines[101] = lines[101], lines[100]
        return lines

    with pytest.raises(RawFormatError, match="line 102: sample number 94 does not increase"):
        run_ingest(_campaign(tmp_path, swap), tmp_path / "c.h5")


def test_header_manifest_mismatch(tmp_path):
    root = _campaign(
        tmp_path, manifest_edit=lambda t: t.replace("sample_rate_hz = 200", "sample_rate_hz = 1000")
    )
    with pytest.raises(ManifestError, match="samples at 200 Hz.*sample_rate_hz = 1000"):
        run_ingest(root, tmp_path / "c.h5")


def test_segment_count_mismatch(tmp_path):
    root = _campaign(
        tmp_path,
        manifest_edit=lambda t: t.replace(
            "currents_a = [0.0, 0.25, 0.5, 0.75, 1.0]", "currents_a = [0.0, 1.0]", 1
        ),
    )
    with pytest.raises(ManifestError, match="5 segments.*lists 2 levels"):
        run_ingest(root, tmp_path / "c.h5")


def test_missing_channel(tmp_path):
    root = _campaign(
        tmp_path,
        manifest_edit=lambda t: t.replace(
            'force_channel = "CHANNEL0"', 'force_channel = "CHANNEL7"'
        ),
    )
    with pytest.raises(ManifestError, match="channel 'CHANNEL7' not in the file"):
        run_ingest(root, tmp_path / "c.h5")


def test_clipped_channel(tmp_path):
    def clip(lines):
        for k in range(8, len(lines)):
            parts = lines[k].split(",")
            if float(parts[2]) > 1.2:
                parts[2] = " 1.2000"
            lines[k] = ",".join(parts)
        return lines

    with pytest.raises(RawFormatError, match="channel 'CHANNEL0' is clipped at its upper limit"):
        run_ingest(_campaign(tmp_path, clip), tmp_path / "c.h5")


def test_missing_file(tmp_path):
    root = _campaign(tmp_path)
    (root / "raw" / "ME5mm3Hz.txt").unlink()
    with pytest.raises(ManifestError, match=r"damper_test\[1\].file: .*ME5mm3Hz.txt does not"):
        run_ingest(root, tmp_path / "c.h5")


def test_bad_number_names_line_and_column(tmp_path):
    def garble(lines):
        lines[500] = lines[500].replace(", -2.99", ", -2.9x9", 1)
        return lines

    with pytest.raises(RawFormatError, match="line 501: 'CHANNEL1' is not a number"):
        run_ingest(_campaign(tmp_path, garble), tmp_path / "c.h5")


def test_corrupt_store(tmp_path):
    store = tmp_path / "c.h5"
    store.write_bytes(b"not hdf5 at all")
    with pytest.raises(StoreError, match="damaged, not readable HDF5"):
        run_ingest(_campaign(tmp_path), store)
    assert store.read_bytes() == b"not hdf5 at all"


def test_store_open_for_writing(tmp_path):
    store = tmp_path / "c.h5"
    root = _campaign(tmp_path)
    run_ingest(root, store)
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import h5py, sys, time; f = h5py.File(sys.argv[1], 'a'); "
            "print('open', flush=True); time.sleep(60)",
            str(store),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "open"
        (root / "campaign.toml").write_text((root / "campaign.toml").read_text() + "\n#\n")
        with pytest.raises(StoreError, match="open in another program"):
            run_ingest(root, store)
    finally:
        holder.kill()
        holder.wait()


def test_gz_and_units(tmp_path):
    import gzip

    p = tmp_path / "mts.txt.gz"
    t = np.arange(2000) / 500.0
    body = "Time (s)\tDisplacement (mm)\tForce (kN)\n" + "".join(
        f"{a:.4f}\t{2 * np.sin(2 * np.pi * 3 * a):.5f}\t{0.5 * np.cos(2 * np.pi * 3 * a):.5f}\n"
        for a in t
    )
    with gzip.open(p, "wt") as fh:
        fh.write("MTS TestSuite export\nSpecimen: damper 1\n" + body)
    raw = read_raw(p)
    assert raw.format == "mts_text"
    assert raw.units == {"Displacement": "mm", "Force": "kN"}
    assert np.max(raw.columns["Displacement"]) == pytest.approx(2e-3, rel=1e-3)
    assert np.max(raw.columns["Force"]) == pytest.approx(500.0, rel=1e-3)
    assert raw.time[1] == pytest.approx(0.002)


def test_unknown_unit_is_refused_where_a_channel_or_the_time_uses_it(tmp_path):
    from vscreen.pipeline.rawio import column_key

    p = tmp_path / "bad.csv"
    p.write_text("time [s],force [furlong],temperature [C]\n0,1,20\n0.1,2,20\n0.2,3,20\n")
    raw = read_raw(p)  # a column nobody uses may carry any unit
    assert raw.columns["temperature"].tolist() == [20, 20, 20]
    with pytest.raises(RawFormatError, match="column 'force': unknown unit 'furlong'"):
        column_key(raw, "force")
    p.write_text("time [fortnight],force [N]\n0,1\n0.1,2\n0.2,3\n")
    with pytest.raises(RawFormatError, match="unknown unit 'fortnight'"):
        read_raw(p)


def test_cli_ingest_json(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "vscreen.cli.main",
            "ingest",
            str(SAMPLE),
            "--store",
            str(tmp_path / "c.h5"),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    rec = json.loads(proc.stdout)
    assert rec["store"].endswith("c.h5") and rec["runs"] == []
    seg = rec["damper_tests"][0]["segments"][4]
    assert set(seg) >= {"current_a", "amplitude_mm", "frequency_hz", "force_amplitude_n"}


def test_cli_ingest_error_is_one_line(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "vscreen.cli.main", "ingest", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2
    assert "no campaign manifest" in proc.stderr and "Traceback" not in proc.stderr


def _plain_damper(tmp_path, t):
    """A plain-CSV damper record (units in brackets) and its manifest, schedule-segmented."""
    root = tmp_path / "plain"
    root.mkdir()
    x = 0.004 * np.sin(2 * np.pi * 2.0 * t) * ((t > 1) & (t < 5) | (t > 7) & (t < 11))
    f = -300 * np.cos(2 * np.pi * 2.0 * t) * (1 + 2 * (t > 6)) * (x != 0)  # against v
    rows = "".join(f"{a:.6f},{b * 1e3:.5f},{c:.3f}\n" for a, b, c in zip(t, x, f, strict=True))
    (root / "rec.csv").write_text("time [s],disp [mm],force [N]\n" + rows)
    (root / "campaign.toml").write_text(
        '[[damper_test]]\nname = "plain"\nfile = "rec.csv"\nformat = "csv"\n'
        'force_channel = "force"\ndisplacement_channel = "disp"\namplitude_mm = 4\n'
        'frequency_hz = 2\nsegmentation = "schedule"\ncurrents_a = [0.0, 1.0]\n'
        "schedule_s = [[0.0, 6.0], [6.0, 12.0]]\n"
    )
    return root


def test_schedule_segmentation_of_plain_csv(tmp_path):
    res = run_ingest(_plain_damper(tmp_path, np.arange(12000) / 1000.0), tmp_path / "c.h5")
    segs = res.damper_records[0].segments
    assert [s.level for s in segs] == [0.0, 1.0]
    assert [round(s.force_amplitude_n) for s in segs] == [300, 900]
    assert segs[0].amplitude_m == pytest.approx(0.004, rel=0.01)


def test_jittery_time_is_an_error(tmp_path):
    t = np.arange(12000) / 1000.0
    t[5000:] += 0.0003 * (np.arange(7000) % 2)  # every other step 30 % off
    with pytest.raises(RawFormatError, match="jittery time base"):
        run_ingest(_plain_damper(tmp_path, t), tmp_path / "c.h5")


def test_irregular_sample_times_resample_when_the_manifest_asks(tmp_path):
    # a software-timed logger: every step 1 ms +- 0.3 ms, at random
    rng = np.random.default_rng(5)
    t = np.cumsum(np.r_[0.0, 1e-3 + 3e-4 * rng.uniform(-1, 1, 11999)])
    root = _plain_damper(tmp_path, t)
    with pytest.raises(RawFormatError, match=r"jittery time base.*resample_hz"):
        run_ingest(root, tmp_path / "a.h5")
    m = root / "campaign.toml"
    m.write_text(m.read_text() + "resample_hz = 1000\n")
    (rec,) = run_ingest(root, tmp_path / "b.h5").damper_records
    assert rec.fs == pytest.approx(1000.0, rel=1e-9)
    assert any("resampled to 1000 Hz by linear interpolation" in w for w in rec.warnings)
    amps = [s.force_amplitude_n for s in rec.segments]
    assert amps == pytest.approx([300, 900], rel=5e-3)
    assert rec.segments[0].amplitude_m == pytest.approx(0.004, rel=5e-3)
    m.write_text(m.read_text().replace("resample_hz = 1000", "resample_hz = 200"))
    with pytest.raises(RawFormatError, match="not within half to twice the file's mean rate"):
        run_ingest(root, tmp_path / "c.h5")
    t[6000:] += 0.01  # 10 ms without samples: not to be filled in
    (tmp_path / "gap").mkdir()
    root = _plain_damper(tmp_path / "gap", t)
    m = root / "campaign.toml"
    m.write_text(m.read_text() + "resample_hz = 1000\n")
    with pytest.raises(RawFormatError, match=r"line 6002: a gap of 0.01.* split the file there"):
        run_ingest(root, tmp_path / "d.h5")


@pytest.mark.parametrize(
    ("fs", "rounding"), [(300.0, "nearest"), (1024.0, "nearest"), (300.0, "down")]
)
def test_times_rounded_to_a_millisecond_are_the_regular_samples_they_round(tmp_path, fs, rounding):
    # 300 Hz in ms steps 3 or 4 ms (33 % "jitter"), 1024 Hz 0 or 1 ms (not increasing)
    ms = np.arange(int(12 * fs)) * 1e3 / fs
    t = (np.round(ms) if rounding == "nearest" else np.floor(ms + 1e-9)) / 1e3
    res = run_ingest(_plain_damper(tmp_path, t), tmp_path / "c.h5")
    (rec,) = res.damper_records
    np.testing.assert_allclose(rec.raw.time - rec.raw.time[0], np.arange(t.size) / fs, atol=2e-5)
    assert any("times rounded to 1 ms; read as the regular" in w for w in rec.warnings)
    amps = [s.force_amplitude_n for s in rec.segments]
    assert amps == pytest.approx([300, 900], rel=2e-3)


def test_cli_twin_json(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "vscreen.cli.main",
            "twin",
            str(tmp_path / "t"),
            "--seed",
            "2",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    rec = json.loads(proc.stdout)
    assert "campaign.toml" in rec["files"] and "truth/truth.toml" in rec["files"]


def test_inspect_tells_the_logger_channels_apart_and_its_entry_ingests_as_shipped(tmp_path, real):
    """The UTFSM logger files name their channels CHANNEL0 and CHANNEL1, force and
    displacement one way in one file and the other way in the next: inspect tells
    them apart by the signals, and its entry, its scales and currents set, ingests
    each file as the shipped manifest does."""
    from vscreen.pipeline.inspection import inspect_file

    shipped = {r.test.file.name: r for r in real.damper_records}
    for name, force, disp in [
        ("ME2mm5Hz.txt", "CHANNEL0", "CHANNEL1"),
        ("ME5mm3Hz.txt", "CHANNEL1", "CHANNEL0"),
        ("ME10mm2Hz.txt", "CHANNEL1", "CHANNEL0"),
    ]:
        got = inspect_file(SAMPLE / "raw" / name)
        assert (got.force_channel, got.displacement_channel) == (force, disp), name
        assert "guessed: the roughest channel" in got.manifest
        ref = shipped[name]
        nominal = ref.test.nominal(0)
        entry = (
            got.manifest.replace("force_scale = 1.0", "force_scale = 980.665")
            .replace("displacement_scale = 0.001", "displacement_scale = 0.010")
            .replace("[0.0, 0.0, 0.0, 0.0, 0.0]", str(CURRENTS))
        )
        # proposed at the placeholder scale of 1 mm/V; the LVDT's is 10 mm/V
        amp = float(entry.split("amplitude_mm = ")[1].split()[0])
        freq = float(entry.split("frequency_hz = ")[1].split()[0])
        assert 10 * amp == pytest.approx(1e3 * ref.segments[0].amplitude_m, rel=0.03), name
        assert freq == pytest.approx(nominal[1], rel=0.03), name
        # the nominal frequency sets the steady window's periods: the shipped one
        entry = entry.replace(f"amplitude_mm = {amp:g}", f"amplitude_mm = {10 * amp:g}")
        entry = entry.replace(f"frequency_hz = {freq:g}", f"frequency_hz = {nominal[1]:g}")
        root = tmp_path / name
        root.mkdir()
        shutil.copy(SAMPLE / "raw" / name, root / name)
        (root / "campaign.toml").write_text('[campaign]\nname = "new"\n\n' + entry)
        (rec,) = run_ingest(root, tmp_path / f"{name}.h5").damper_records
        for s, r in zip(rec.segments, ref.segments, strict=True):
            assert s.level == r.level
            np.testing.assert_array_equal(s.force, r.force)
            np.testing.assert_array_equal(s.displacement, r.displacement)


def _swapped(text: str, sign: int) -> str:
    """The 2 mm / 5 Hz entry with its force and displacement channels swapped."""
    head, _, rest = text.partition('name = "5mm_3Hz"')
    head = head.replace('force_channel = "CHANNEL0"', 'force_channel = "X"')
    head = head.replace('displacement_channel = "CHANNEL1"', 'displacement_channel = "CHANNEL0"')
    head = head.replace('force_channel = "X"', 'force_channel = "CHANNEL1"')
    return head.replace("force_sign = -1", f"force_sign = {sign}", 1) + _ + rest


@pytest.mark.parametrize("sign", [-1, 1])
def test_swapped_force_and_displacement_channels_are_said_to_be(tmp_path, sign):
    """Named the wrong way round (the UTFSM files swap them from one file to the next),
    the LVDT's smooth signal is read as the force: with the shipped sign it puts energy
    in, and the error says to swap the channels before it offers the sign; with the
    sign flipped the force read as a stroke is 5.7 times the manifest's at 0.75 A, and
    that error says to swap them too."""
    root = _campaign(tmp_path, manifest_edit=lambda t: _swapped(t, sign))
    with pytest.raises(ManifestError, match="look swapped .*CHANNEL1.* 8x more") as err:
        run_ingest(root, tmp_path / "c.h5")
    if sign == -1:
        assert "swap them in damper_test '2mm_5Hz' (else set force_sign = 1" in str(err.value)
    else:
        assert "0.75 A segment: amplitude 11.5 mm, 5.73 times the manifest's 2 mm" in str(err.value)
        assert "swap them (else fix displacement_scale" in str(err.value)


def test_channels_named_right_are_not_said_to_be_swapped(real):
    assert not [w for w in real.warnings if "swapped" in w]


def _with_a_still_segment(path: Path) -> None:
    """ME2mm5Hz.txt with a DAQ Resume paused again a second later, the piston at rest,
    after its first level: six segments for five levels."""
    from datetime import datetime, timedelta

    head, rows = path.read_text().splitlines()[:7], path.read_text().splitlines()[7:]
    at = next(i for i, r in enumerate(rows) if r.endswith("DAQ Pause"))
    n, stamp, *values = (v.strip() for v in rows[at].split(",")[:4])
    when = datetime.strptime(stamp, "%m/%d/%Y %I:%M:%S.%f %p")
    still = []
    for k in range(200):
        s = when + timedelta(seconds=5.0 + 0.005 * k)
        text = s.strftime("%m/%d/%Y %I:%M:%S.") + f"{s.microsecond // 1000:03d} " + s.strftime("%p")
        event = ", DAQ Resume" if k == 0 else ", DAQ Pause" if k == 199 else ""
        still.append(f"0,   {text}, {values[0]}, {values[1]}{event}")
    rows = rows[: at + 1] + still + rows[at + 1 :]
    renumbered = [f"{k + 1:10d}," + r.split(",", 1)[1] for k, r in enumerate(rows)]
    head[4] = f"Sample Count:  {len(rows)}"
    path.write_text("\n".join(head + renumbered) + "\n")


def test_a_daq_segment_without_motion_is_named_and_left_out_by_a_schedule(tmp_path, real):
    """A Resume paused again at once gives the file a segment more than its levels:
    ingest says how many and where to look; inspect lists the segments, finds the one
    where the piston does not move, and proposes a schedule of the others, which
    ingests as the shipped file does."""
    from vscreen.pipeline.inspection import inspect_file

    root = _campaign(tmp_path)
    path = root / "raw" / "ME2mm5Hz.txt"
    _with_a_still_segment(path)
    counts = "6 segments between DAQ events, the manifest lists 5"
    with pytest.raises(ManifestError, match=counts) as e:
        run_ingest(root, tmp_path / "c.h5")
    assert "vscreen inspect ME2mm5Hz.txt lists them" in str(e.value)
    got = inspect_file(path)
    assert "but for 2 (9.3-10.295 s), in which the piston does not move" in got.manifest
    schedule = got.manifest.split("schedule_s = ")[1].splitlines()[0]
    assert len(json.loads(schedule)) == 5
    text = (root / "campaign.toml").read_text()
    entry = f'segmentation = "schedule"\nschedule_s = {schedule}'
    (root / "campaign.toml").write_text(text.replace('segmentation = "events"', entry, 1))
    rec = run_ingest(root, tmp_path / "c.h5").damper_records[0]
    ref = real.damper_records[0]
    for s, r in zip(rec.segments, ref.segments, strict=True):
        assert s.level == r.level
        assert s.amplitude_m == pytest.approx(r.amplitude_m, rel=1e-3)
        assert s.force_amplitude_n == pytest.approx(r.force_amplitude_n, rel=1e-3)
