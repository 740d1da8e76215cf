"""Damper records that are not one steady sine from the UTFSM rig.

Rest before and after the test (at one end of the stroke), slow rounded
reversals on a coarse quantisation, swept sines and random histories, a
voltage-driven rig that writes one level per plain-CSV file, and several bad
records in one campaign.
"""

from __future__ import annotations

import codecs
import json
import math
import subprocess
import sys
from datetime import datetime, timedelta
from pathlib import Path

import h5py
import numpy as np
import pytest

from vscreen.model.boucwen import bw_response
from vscreen.model.dampers import damper_response
from vscreen.model.params import BoucWenParams, SpencerParams
from vscreen.pipeline.identify import record_temperatures
from vscreen.pipeline.ingest import run_ingest
from vscreen.pipeline.manifest import ManifestError
from vscreen.pipeline.rawio import RawFormatError, read_raw, si_affine

FS = 100.0
MODEL = BoucWenParams(current=0.0, alpha=2e4, beta=1.5e4, A=3.5e4, gamma=120 / 1.0, c=900.0)
"""A damper of the UTFSM kind at a low level (yields over ~0.03 mm, ~120 N hysteretic)."""


def _force(x: np.ndarray, fs: float, level: float) -> np.ndarray:
    v = np.gradient(x, 1 / fs)
    f, _ = bw_response(MODEL, x, v, 1 / fs)
    return (1 + level) * f


def _write_csv(path: Path, t, x_m, f_n, q_mm: float = 0.01) -> None:
    """time [s], displacement [mm] quantised to q_mm, force [N] as a rig writes them."""
    x_mm = np.round(x_m * 1e3 / q_mm) * q_mm
    rows = "".join(f"{a:.3f},{b:.2f},{c:.1f}\n" for a, b, c in zip(t, x_mm, f_n, strict=True))
    path.write_text("time,displacement,force\n" + rows)


def _rig(tmp_path: Path, motions: dict[str, tuple[np.ndarray, float]], extra: str = "") -> Path:
    """A voltage-driven rig: one file per level, plain CSV without units, 100 Hz."""
    root = tmp_path / "rig"
    root.mkdir(exist_ok=True)
    text = ['[campaign]\nname = "rig"\n']
    for name, (x, level) in motions.items():
        t = np.arange(x.size) / FS
        _write_csv(root / f"{name}.csv", t, x, _force(x, FS, level))
        text.append(
            f'[[damper_test]]\nname = "{name}"\nfile = "{name}.csv"\nformat = "csv"\n'
            'force_channel = "force"\ndisplacement_channel = "displacement"\n'
            "displacement_scale = 0.001\nsample_rate_hz = 100\n"
            f'segmentation = "file"\ncontrol = "voltage_v"\nvoltages_v = [{level}]\n{extra}'
        )
    (root / "campaign.toml").write_text("\n".join(text))
    return root


def _slow_sine_resting_at_top(amp=0.0125, freq=0.25, rest_s=0.9, cycles=5) -> np.ndarray:
    """A slow large stroke that starts and ends resting at the top of its stroke."""
    t = np.arange(int(cycles * FS / freq)) / FS
    rest = np.full(int(rest_s * FS), amp)
    return np.concatenate([rest, amp * np.cos(2 * np.pi * freq * t), rest])


def test_rest_at_one_end_and_slow_reversals_are_not_clipping(tmp_path):
    x = _slow_sine_resting_at_top()
    res = run_ingest(
        _rig(tmp_path, {"slow": (x, 0.0)}, "amplitude_mm = 12.5\nfrequency_hz = 0.25\n"),
        tmp_path / "c.h5",
    )
    (seg,) = res.damper_records[0].segments
    # the rest is trimmed by motion: the window starts after it (one period of ramp less)
    assert seg.index[0] >= int(0.9 * FS)
    assert seg.index[1] <= x.size - int(0.9 * FS)
    # offset of the displacement is the stroke's centre, not pulled toward the resting end
    assert abs(seg.displacement_offset_m) < 1e-4
    assert seg.amplitude_m == pytest.approx(0.0125, rel=0.01)
    assert res.damper_tests[0].segments[0].level_unit == "V"
    assert res.damper_tests[0].segments[0].current_a is None
    with h5py.File(res.store) as h5:
        a = h5["damper_tests/slow/segments/00"].attrs
        assert a["level_unit"] == "V" and "current_a" not in a


def test_true_saturation_is_still_refused_with_its_unit(tmp_path):
    t = np.arange(int(8 * FS)) / FS
    x = np.clip(0.005 * np.sin(2 * np.pi * 2 * t), -1, 0.004)  # a rail at 4 mm
    root = _rig(tmp_path, {"sat": (x, 0.0)}, "amplitude_mm = 5\nfrequency_hz = 2\n")
    rail = r"'displacement' is clipped at its upper limit 4 \(= 0.004 m\)"
    with pytest.raises(RawFormatError, match=rail):
        run_ingest(root, tmp_path / "c.h5")


def test_a_sharp_peak_quantised_flat_is_not_clipping(tmp_path):
    """An accelerometer logged at 2 kHz to four digits: an impact's ringing on a 29 Hz
    vibration peaks sharply at the channel's maximum, three samples at 1.7990 V (the
    twin's screen E, seed 31), reached from 7 mV a sample (a quarter of the fast slope)
    but already slowing onto its top; refused as clipped before. The same vibration
    cut at a rail below its crest still is."""
    from vscreen.pipeline.rawio import check_clipping

    fs = 2000.0
    t = np.arange(int(fs)) / fs
    v = np.round(1.5 + 0.26 * np.sin(2 * np.pi * 29 * t), 4)
    i = 1000 + int(np.argmax(v[1000:1070]))  # a crest, where the logged peak goes
    v[i - 7 : i] = [1.7656, 1.7737, 1.7696, 1.7726, 1.7840, 1.7944, 1.7985]
    v[i : i + 7] = [1.7990, 1.7990, 1.7990, 1.7972, 1.7924, 1.7853, 1.7765]
    for name, x in (("peak", v), ("rail", np.minimum(v, 1.75))):
        path = tmp_path / f"{name}.csv"
        rows = "".join(f"{a:.4f},{b:.4f}\n" for a, b in zip(t, x, strict=True))
        path.write_text("time,acc\n" + rows)
        raw = read_raw(path)
        if name == "peak":
            check_clipping(raw.columns["acc"], "acc", raw)
        else:
            with pytest.raises(RawFormatError, match="'acc' is clipped at its upper limit 1.75"):
                check_clipping(raw.columns["acc"], "acc", raw)


def test_declared_range_limit(tmp_path):
    t = np.arange(int(8 * FS)) / FS
    x = 0.005 * np.sin(2 * np.pi * 2 * t)
    extra = "amplitude_mm = 5\nfrequency_hz = 2\ndisplacement_limits = [-4.5, 4.5]\n"
    with pytest.raises(RawFormatError, match="clipped at its declared upper limit 4.5"):
        run_ingest(_rig(tmp_path, {"lim": (x, 0.0)}, extra), tmp_path / "c.h5")


def _chirp(f0=0.5, f1=8.0, seconds=20.0, amp=0.004, rest_s=1.5) -> np.ndarray:
    t = np.arange(int(seconds * FS)) / FS
    phase = 2 * np.pi * (f0 * t + 0.5 * (f1 - f0) / seconds * t**2)
    x = amp * np.sin(phase) * np.minimum(1, t / 0.5)  # a short amplitude ramp
    rest = np.zeros(int(rest_s * FS))
    return np.concatenate([rest, x, np.full(rest.size, x[-1])])


def _random(seconds=20.0, rms=0.002, band=(0.3, 6.0), seed=3, rest_s=1.5) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = int(seconds * FS)
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1 / FS)
    spec[(f < band[0]) | (f > band[1])] = 0
    x = np.fft.irfft(spec, n)
    x *= rms / x.std() * np.minimum(1, np.minimum(np.arange(n), n - np.arange(n)) / 50)
    return np.concatenate([np.zeros(int(rest_s * FS)), x, np.zeros(int(rest_s * FS))])


@pytest.mark.parametrize(("kind", "motion"), [("sweep", _chirp()), ("random", _random())])
def test_sweep_and_random_keep_their_moving_window(tmp_path, kind, motion):
    root = _rig(tmp_path, {kind: (motion, 0.5)}, f'excitation = "{kind}"\n')
    res = run_ingest(root, tmp_path / "c.h5")
    (seg,) = res.damper_records[0].segments
    rest = int(1.5 * FS)
    # rest trimmed, the motion kept whole (within the detector's resolution)
    assert rest - 0.3 * FS <= seg.index[0] <= rest + 0.3 * FS
    assert motion.size - rest - 0.3 * FS <= seg.index[1] <= motion.size - rest + 0.3 * FS
    assert seg.period_samples == 0
    lo, hi = seg.frequency_range_hz
    if kind == "sweep":
        assert 0.4 <= lo <= 1.5 and 6.5 <= hi <= 8.5
    else:
        assert 0.2 <= lo <= 1.0 and 3.0 <= hi <= 6.5
    # the Savitzky-Golay velocity follows the motion
    v = np.gradient(motion, 1 / FS)[seg.index[0] : seg.index[1]]
    assert np.sqrt(np.mean((seg.velocity - v) ** 2)) < 0.05 * np.sqrt(np.mean(v**2))
    assert not [w for w in res.warnings if "of the time" in w]  # balanced motion


def test_a_one_way_random_record_warns_that_its_force_offset_is_biased(tmp_path):
    # one long stroke down, a short one back: an MR force's mean is not its offset
    t = np.arange(int(4 * FS)) / FS
    down, back = 0.01 * (np.cos(np.pi * t[:300] / 3) - 1), 0.0025 * (1 - np.cos(np.pi * t[:100]))
    x = np.concatenate([down, down[-1] + back])
    motion = np.concatenate([np.zeros(150), x, np.full(150, x[-1])])
    root = _rig(tmp_path, {"oneway": (motion, 0.0)}, 'excitation = "random"\n')
    res = run_ingest(root, tmp_path / "c.h5")
    (w,) = [w for w in res.warnings if "of the time" in w]
    assert "toward negative displacement" in w and "give force_offset" in w
    text = root.joinpath("campaign.toml").read_text() + "force_offset = 0\n"
    root.joinpath("campaign.toml").write_text(text)
    res = run_ingest(root, tmp_path / "c2.h5")
    assert not [w for w in res.warnings if "of the time" in w]


def test_every_refusal_is_reported_and_skip_bad_ingests_the_rest(tmp_path):
    t = np.arange(int(8 * FS)) / FS
    good = 0.005 * np.sin(2 * np.pi * 2 * t)
    root = _rig(
        tmp_path,
        {"good": (good, 0.0), "bad1": (good, 1.0), "bad2": (good, 2.0)},
        "amplitude_mm = 5\nfrequency_hz = 2\n",
    )
    for name in ("bad1", "bad2"):  # cut each file to a header and one row
        f = root / f"{name}.csv"
        f.write_text("".join(f.read_text().splitlines(keepends=True)[:2]))
    store = tmp_path / "c.h5"
    with pytest.raises(RawFormatError, match=r"2 of 3 records refused") as err:
        run_ingest(root, store)
    msg = str(err.value)
    assert "'bad1'" in msg and "'bad2'" in msg and "bad1.csv" in msg and "bad2.csv" in msg
    assert not store.exists()
    res = run_ingest(root, store, skip_bad=True)
    assert [r.test.name for r in res.damper_records] == ["good"]
    assert set(res.skipped) == {"damper_test 'bad1'", "damper_test 'bad2'"}
    assert any(w.startswith("skipped damper_test 'bad1'") for w in res.warnings)
    with h5py.File(store) as h5:
        assert set(json.loads(h5.attrs["skipped_json"])) == set(res.skipped)
        assert list(h5["damper_tests"]) == ["good"]


def test_cli_skip_bad(tmp_path):
    t = np.arange(int(8 * FS)) / FS
    good = 0.005 * np.sin(2 * np.pi * 2 * t)
    root = _rig(
        tmp_path, {"good": (good, 0.0), "bad": (good, 1.0)}, "amplitude_mm = 5\nfrequency_hz = 2\n"
    )
    (root / "bad.csv").write_text("time,displacement,force\n0,1,2\n")
    cmd = [sys.executable, "-m", "vscreen.cli.main", "ingest", str(root), "--store"]
    proc = subprocess.run([*cmd, str(tmp_path / "a.h5")], capture_output=True, text=True)
    assert proc.returncode == 2 and "bad.csv" in proc.stderr and "Traceback" not in proc.stderr
    proc = subprocess.run(
        [*cmd, str(tmp_path / "b.h5"), "--skip-bad"], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    assert "skipped damper_test 'bad'" in proc.stderr


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ("levels = [0.0]", "give the levels once"),
        ('control = "current_a"', "control = 'current_a'; name them currents_a"),
        ('excitation = "step"', "excitation: expected one of sine, sweep, random"),
        ("displacement_limits = [5, -5]", "low < high"),
        ('time_column = " "', "time_column: must not be empty"),
        ('format = "logger_csv"\ntime_column = "t"', "a logger export is timed by its header"),
    ],
)
def test_manifest_levels_and_excitation_errors(tmp_path, edit, message):
    t = np.arange(int(8 * FS)) / FS
    sine = "amplitude_mm = 5\nfrequency_hz = 2\n"
    root = _rig(tmp_path, {"a": (0.005 * np.sin(2 * np.pi * 2 * t), 0.0)}, sine)
    m = root / "campaign.toml"
    text = m.read_text()
    if edit.startswith("control"):
        text = text.replace('control = "voltage_v"', edit)
    elif edit.startswith("format"):
        text = text.replace('format = "csv"', edit)
    else:
        text += edit + "\n"
    m.write_text(text)
    with pytest.raises(ManifestError, match=message):
        run_ingest(root, tmp_path / "c.h5")


def test_a_force_signed_the_other_way_round_is_refused_with_the_fix(tmp_path):
    t = np.arange(int(8 * FS)) / FS
    sine = "amplitude_mm = 5\nfrequency_hz = 2\n"
    root = _rig(tmp_path, {"a": (0.005 * np.sin(2 * np.pi * 2 * t), 0.0)}, sine)
    run_ingest(root, tmp_path / "ok.h5")
    m = root / "campaign.toml"
    m.write_text(m.read_text() + "force_sign = -1\n")
    with pytest.raises(ManifestError, match=r"pushes the piston along .*set force_sign = 1 "):
        run_ingest(root, tmp_path / "c.h5")


def test_a_force_that_does_no_work_is_a_recorded_warning(tmp_path):
    t = np.arange(int(8 * FS)) / FS
    x = 0.005 * np.sin(2 * np.pi * 2 * t)
    root = tmp_path / "spring"
    root.mkdir()
    _write_csv(root / "s.csv", t, x, -2e5 * x)  # a spring: F in phase with x
    (root / "campaign.toml").write_text(
        '[[damper_test]]\nname = "s"\nfile = "s.csv"\nformat = "csv"\n'
        'force_channel = "force"\ndisplacement_channel = "displacement"\n'
        "displacement_scale = 0.001\namplitude_mm = 5\nfrequency_hz = 2\n"
        'segmentation = "file"\ncurrents_a = [0]\n'
    )
    (rec,) = run_ingest(root, tmp_path / "c.h5").damper_records
    assert any("dissipates 0 % of its force's work" in w for w in rec.warnings)


@pytest.mark.parametrize(("freq", "tol"), [(10.0, 0.002), (15.0, 0.006), (20.0, 0.025)])
def test_a_100_hz_rig_near_the_screens_frequency_keeps_its_piston_speed(tmp_path, freq, tol):
    # 5-10 samples a period: the cubic over 5 samples gave 0.5 / 2.4 / 6.9 % too little
    t = np.arange(int(6 * FS)) / FS
    x = 0.005 * np.sin(2 * np.pi * freq * t)
    sine = f"amplitude_mm = 5\nfrequency_hz = {freq:g}\n"
    root = _rig(tmp_path, {"a": (x, 0.0)}, sine)
    (seg,) = run_ingest(root, tmp_path / "c.h5").damper_records[0].segments
    # the speed's amplitude: a sinusoid fitted to the samples (none need sit on a peak)
    w = 2 * np.pi * freq
    tk = t[seg.index[0] : seg.index[1]]
    basis = np.column_stack([np.cos(w * tk), np.sin(w * tk)])
    coef, *_ = np.linalg.lstsq(basis, seg.velocity, rcond=None)
    assert float(np.hypot(*coef)) == pytest.approx(w * 0.005, rel=tol)


def test_sine_needs_its_frequency(tmp_path):
    t = np.arange(int(8 * FS)) / FS
    root = _rig(tmp_path, {"a": (0.005 * np.sin(2 * np.pi * 2 * t), 0.0)}, "amplitude_mm = 5\n")
    with pytest.raises(ManifestError, match="frequency_hz: missing"):
        run_ingest(root, tmp_path / "c.h5")


def test_a_too_short_random_record_is_one_line(tmp_path):
    x = _random()[400:412]
    root = _rig(tmp_path, {"tiny": (x, 0.0)}, 'excitation = "random"\n')
    with pytest.raises(RawFormatError, match="12 samples, too short to find its motion"):
        run_ingest(root, tmp_path / "c.h5")


def _per_level_cases(tmp_path: Path) -> Path:
    """Two excitation cases, each written one file per level, tied by ``case``."""
    t = np.arange(int(8 * FS)) / FS
    motions = {}
    for case, amp, freq in (("slow", 0.008, 1.0), ("fast", 0.003, 3.0)):
        for level in (0.0, 2.0):
            motions[f"{case}_{level:g}V"] = (amp * np.sin(2 * np.pi * freq * t), level)
    root = _rig(tmp_path, motions)
    text = root.joinpath("campaign.toml").read_text()
    for name in motions:
        case, amp, freq = ("slow", 8, 1) if name.startswith("slow") else ("fast", 3, 3)
        text = text.replace(
            f'name = "{name}"\n',
            f'name = "{name}"\ncase = "{case}"\namplitude_mm = {amp}\nfrequency_hz = {freq}\n',
        )
    root.joinpath("campaign.toml").write_text(text)
    return root


def test_files_of_one_case_at_other_levels_are_one_case_to_the_fit(tmp_path):
    from vscreen.pipeline.identify import identify_damper, read_damper_records

    store = tmp_path / "c.h5"
    run_ingest(_per_level_cases(tmp_path), store)
    groups = read_damper_records(store)
    assert {lvl: sorted(r.name for r in recs) for lvl, recs in groups.items()} == {
        0.0: ["fast", "slow"],
        2.0: ["fast", "slow"],
    }
    res = identify_damper(store, holdout=("fast",), workers=1)
    assert {lvl: set(h) for lvl, h in res.heldout.items()} == {0.0: {"fast"}, 2.0: {"fast"}}
    assert all(h["fast"] < 0.1 for h in res.heldout.values())


def test_one_case_may_not_record_a_level_twice(tmp_path):
    root = _per_level_cases(tmp_path)
    m = root / "campaign.toml"
    m.write_text(m.read_text().replace('case = "fast"', 'case = "slow"', 1))
    with pytest.raises(ManifestError, match=r"both record case 'slow' at 0 V"):
        run_ingest(root, tmp_path / "c.h5")


# -- files without a line of column names (MATLAB's save -ascii) ---------------------------

COLUMNS = 'columns = ["time (s)", "displacement (mm)", "velocity (mm/s)", "force (N)"]\n'


def _matlab_ascii(path: Path, t, x_m, f_n) -> None:
    """``save -ascii`` of [t, x_mm, v_mm_s, f_N]: ``%15.7e`` fields, three blanks apart,
    no header (the UTFSM authors' preprocessed files)."""
    v = np.gradient(x_m, t)
    rows = np.column_stack([t, 1e3 * x_m, 1e3 * v, f_n])
    path.write_text("".join("".join(f"{c:15.7e}" for c in r) + "\n" for r in rows))


def _headerless(tmp_path: Path, columns: str = COLUMNS) -> Path:
    root = tmp_path / "pp"
    root.mkdir()
    t = np.arange(int(6 * FS)) / FS
    x = 0.005 * np.sin(2 * np.pi * 2.0 * t)
    _matlab_ascii(root / "5mm2Hz0A.txt", t, x, _force(x, FS, 0.0))
    (root / "campaign.toml").write_text(
        '[campaign]\nname = "pp"\n\n[[damper_test]]\nname = "5mm2Hz0A"\nfile = "5mm2Hz0A.txt"\n'
        'force_channel = "force"\ndisplacement_channel = "displacement"\n'
        'amplitude_mm = 5\nfrequency_hz = 2\nsegmentation = "file"\ncurrents_a = [0]\n' + columns
    )
    return root


def test_a_file_without_column_names_reads_with_the_manifests_columns(tmp_path):
    res = run_ingest(_headerless(tmp_path), tmp_path / "c.h5")
    (seg,) = res.damper_records[0].segments
    assert seg.amplitude_m == pytest.approx(0.005, rel=5e-3)
    assert seg.frequency_hz == pytest.approx(2.0, rel=1e-3)
    raw = res.damper_records[0].raw
    assert raw.units == {"displacement": "mm", "velocity": "mm/s", "force": "N"}
    assert raw.first_data_line == 1


@pytest.mark.parametrize(
    "columns, message",
    [
        ("", r"line 1 holds numbers, not column names .*columns = \["),
        ('columns = ["time (s)", "displacement (mm)", "force (N)"]\n', "4 fields, the manifest"),
        (
            'columns = ["time (s)", "force (mm)", "velocity (mm/s)", "force (N)"]\n',
            "the manifest's columns name 'force' twice",
        ),
        (
            'columns = ["t_s", "displacement (mm)", "velocity (mm/s)", "force (N)"]\n',
            "the manifest's columns name no time column",
        ),
    ],
)
def test_headerless_file_errors_say_how_to_name_its_columns(tmp_path, columns, message):
    with pytest.raises(RawFormatError, match=message):
        run_ingest(_headerless(tmp_path, columns), tmp_path / "c.h5")


def test_columns_on_a_file_that_names_its_own_is_refused(tmp_path):
    root = _rig(tmp_path, {"a": (0.003 * np.sin(2 * np.pi * np.arange(400) / FS), 0.0)})
    text = root.joinpath("campaign.toml").read_text().replace('format = "csv"\n', "")
    root.joinpath("campaign.toml").write_text(
        text + 'columns = ["time (s)", "displacement (mm)", "force (N)"]\nexcitation = "random"\n'
    )
    with pytest.raises(RawFormatError, match="line 1 names the columns .*remove `columns`"):
        run_ingest(root, tmp_path / "c.h5")


@pytest.mark.parametrize("bad", [[], "time (s)", ["time (s)", ""], ["time (s)", 3]])
def test_manifest_columns_must_be_a_list_of_names(tmp_path, bad):
    root = _headerless(tmp_path, "")
    text = root.joinpath("campaign.toml").read_text()
    root.joinpath("campaign.toml").write_text(text + f"columns = {json.dumps(bad)}\n")
    with pytest.raises(ManifestError, match="columns: "):
        run_ingest(root, tmp_path / "c.h5")


def _level_channel_file(tmp_path: Path, control: str, levels, noise: float, rise_s: float):
    """One file, 4 s of a 5 mm, 2 Hz sine per level, and a level channel as logged:
    commanded (exact) or measured (noise, and a coil's first-order rise)."""
    from scipy.signal import lfilter

    root = tmp_path / "lv"
    root.mkdir()
    n = int(4 * FS)
    t = np.arange(n * len(levels)) / FS
    x = 0.005 * np.sin(2 * np.pi * 2.0 * t)
    lev = np.repeat(levels, n).astype(float)
    f = np.concatenate([_force(x[k * n : (k + 1) * n], FS, L) for k, L in enumerate(levels)])
    if rise_s:
        a = np.exp(-1 / (rise_s * FS))
        lev = lfilter([1 - a], [1, -a], lev)
    lev += np.random.default_rng(3).normal(0, noise, lev.size)
    unit = "A" if control == "current_a" else "V"
    rows = "".join(
        f"{a:.3f},{1e3 * b:.4f},{c:.2f},{d:.4f}\n" for a, b, c, d in zip(t, x, f, lev, strict=True)
    )
    (root / "rec.csv").write_text(f"time (s),displacement (mm),force (N),Level ({unit})\n" + rows)
    key = "currents_a" if control == "current_a" else "voltages_v"
    (root / "campaign.toml").write_text(
        '[campaign]\nname = "lv"\n\n[[damper_test]]\nname = "rec"\nfile = "rec.csv"\n'
        'force_channel = "force"\ndisplacement_channel = "displacement"\n'
        f'amplitude_mm = 5\nfrequency_hz = 2\nsegmentation = "current_channel"\n'
        f'current_channel = "Level"\ncontrol = "{control}"\n{key} = {list(levels)}\n'
    )
    return root


@pytest.mark.parametrize(
    ("control", "levels", "noise", "rise_s"),
    [
        ("current_a", (0.0, 0.25, 0.5, 0.75, 1.0), 0.0, 0.0),  # a commanded channel
        ("current_a", (0.0, 0.25, 0.5, 0.75, 1.0), 0.015, 0.05),  # measured: 1.5 % noise
        ("voltage_v", (0.0, 1.25, 2.5, 3.75, 5.0), 0.05, 0.02),
    ],
    ids=["commanded", "measured-current", "measured-voltage"],
)
def test_a_level_channel_cuts_one_file_into_its_levels(tmp_path, control, levels, noise, rise_s):
    # before: levels rounded to 0.05 flickered with a measured channel's noise, so
    # a 10 mA noise left no run of 1 s, and the file was refused
    root = _level_channel_file(tmp_path, control, levels, noise, rise_s)
    (rec,) = run_ingest(root, tmp_path / "c.h5").damper_records
    assert [s.level for s in rec.segments] == list(levels)
    for k, s in enumerate(rec.segments):
        assert s.frequency_hz == pytest.approx(2.0, rel=2e-3)
        # each level's window lies inside its 4 s, the coil's rise left out
        assert k * 4 * FS <= s.index[0] and s.index[1] <= (k + 1) * 4 * FS


def test_a_level_channel_that_disagrees_with_the_manifest_says_what_it_shows(tmp_path):
    root = _level_channel_file(tmp_path, "voltage_v", (0.0, 2.5, 5.0), 0.05, 0.02)
    m = root / "campaign.toml"
    m.write_text(m.read_text().replace("[0.0, 2.5, 5.0]", "[0.0, 5.0]"))
    with pytest.raises(ManifestError, match=r"shows 3 levels of at least 1 s \(0, 2.5, 5 V\)"):
        run_ingest(root, tmp_path / "c.h5")
    m.write_text(m.read_text().replace("[0.0, 5.0]", "[0.0, 2.0, 5.0]"))
    with pytest.raises(ManifestError, match=r"level channel reads 2.50. V, the manifest lists 2 V"):
        run_ingest(root, tmp_path / "c.h5")


def _level_runs(tmp_path: Path, runs: list[tuple[float, float]]) -> Path:
    """A 5 mm, 2 Hz sine under a commanded voltage held at each (level, seconds) in turn."""
    root = _level_channel_file(tmp_path, "voltage_v", (0.0,), 0.0, 0.0)
    lev = np.concatenate([np.full(int(round(s * FS)), v) for v, s in runs])
    t = np.arange(lev.size) / FS
    x = 0.005 * np.sin(2 * np.pi * 2.0 * t)
    f = _force(x, FS, 0.0) * (1 + lev)
    rows = "".join(
        f"{a:.3f},{1e3 * b:.4f},{c:.2f},{d:.4f}\n" for a, b, c, d in zip(t, x, f, lev, strict=True)
    )
    (root / "rec.csv").write_text("time (s),displacement (mm),force (N),Level (V)\n" + rows)
    m = root / "campaign.toml"
    m.write_text(m.read_text().replace("voltages_v = [0.0]\n", ""))
    return root


def test_a_level_that_switches_during_the_record_is_refused_saying_so(tmp_path):
    # before: a random on/off voltage (as in Dyke's NEES white-noise tests) gave
    # "0 segments" and an empty store, without a word
    rng = np.random.default_rng(2)
    runs = [(2.25 * (k % 2), float(s)) for k, s in enumerate(rng.uniform(0.05, 0.3, 60))]
    with pytest.raises(
        ManifestError,
        match=r"'Level' holds no level for 1 s or more: it "
        r"changes level 59 times, every 0.1. s .*random-voltage test",
    ):
        run_ingest(_level_runs(tmp_path, runs), tmp_path / "c.h5")
    (tmp_path / "short").mkdir()
    short = _level_runs(tmp_path / "short", [(1.0, 0.8)])
    with pytest.raises(ManifestError, match=r"no level for 1 s or more: the record lasts 0.8 s"):
        run_ingest(short, tmp_path / "d.h5")


def test_a_short_run_of_one_level_left_out_is_a_recorded_warning(tmp_path):
    root = _level_runs(tmp_path, [(0.0, 4.0), (2.0, 0.5), (1.0, 4.0)])
    (rec,) = run_ingest(root, tmp_path / "c.h5").damper_records
    assert [s.level for s in rec.segments] == [0.0, 1.0]
    (w,) = [w for w in rec.warnings if "shorter than 1 s" in w]
    assert "1 runs of one level shorter than 1 s (lines 402-451 the first; 0.5 s in all)" in w


def _nees_export(path: Path, seconds: float, volts, drop: int | None = None) -> np.ndarray:
    """A damper test as Dyke's NEES converted CSVs write it (3004.8 Hz; time, force and
    the rest to 5-7 significant digits; quoted names, a separator at each line's end,
    the rate in the first row only; cm and cm/s; force along the piston's velocity)."""
    fs = 3004.8
    t = np.arange(int(seconds * fs)) / fs
    d = 1.5 * np.sin(2 * np.pi * 2.5 * t)  # cm
    v = np.gradient(d, 1 / fs)
    f = 900 * np.tanh(v / 3) + 20 * v + np.random.default_rng(4).normal(0, 5, t.size)
    y = np.broadcast_to(volts, t.shape)
    rows = [
        f"{a:.6g},{b:.5g},{c:.5g},{'3004.8' if k == 0 else ''},{e:.5g},{g:.7g},\n"
        for k, (a, b, c, e, g) in enumerate(zip(t, d, y, v, f, strict=True))
        if k != drop
    ]
    path.write_text('"t","D","Y","fs","V","F",\n' + "".join(rows))
    return t


def test_a_nees_export_with_times_to_six_significant_digits(tmp_path):
    # before: past 10 s its times step 0.3 or 0.4 ms (0.1 ms resolution at 3 kHz) and
    # the file was refused as a jittery time base
    root = tmp_path / "nees"
    root.mkdir()
    t = _nees_export(root / "c2v.csv", 12.0, 2.25)
    (root / "campaign.toml").write_text(
        '[[damper_test]]\nname = "c2v"\nfile = "c2v.csv"\nforce_channel = "F"\n'
        'force_sign = -1\ndisplacement_channel = "D"\ndisplacement_scale = 0.01\n'
        'current_channel = "Y"\nsegmentation = "current_channel"\ncontrol = "voltage_v"\n'
        "amplitude_mm = 15\nfrequency_hz = 2.5\n"
    )
    (rec,) = run_ingest(root, tmp_path / "c.h5").damper_records
    assert rec.fs == pytest.approx(3004.8, rel=1e-6)
    np.testing.assert_allclose(rec.raw.time, t, atol=1e-6)
    assert "" not in rec.raw.columns  # the empty field at each line's end
    assert any("printed to 6 significant digits (steps of up to 0.1 ms)" in w for w in rec.warnings)
    (seg,) = rec.segments
    assert seg.level == pytest.approx(2.25) and seg.amplitude_m == pytest.approx(0.015, rel=1e-3)
    # a sample missing past 10 s is a gap still, not a rounding
    _nees_export(root / "c2v.csv", 12.0, 2.25, drop=33000)
    (rec,) = run_ingest(root, tmp_path / "d.h5").damper_records
    assert not any("significant digits" in w for w in rec.warnings)
    assert any("line 33002: gap of 0.0007 s in time" in w for w in rec.warnings)


def test_inspect_guesses_a_nees_exports_symbols_and_its_force_sign(tmp_path):
    from vscreen.pipeline.inspection import inspect_file

    root = tmp_path / "nees"
    root.mkdir()
    _nees_export(root / "c0v.csv", 4.0, 0.0)
    got = inspect_file(root / "c0v.csv")
    assert (got.force_channel, got.displacement_channel) == ("F", "D")
    assert "force_sign = -1 " in got.manifest
    # as proposed, but in cm (the file does not say so): its amplitude at that scale too
    entry = got.manifest.replace("displacement_scale = 0.001", "displacement_scale = 0.01")
    entry = entry.replace("amplitude_mm = 1.5 ", "amplitude_mm = 15 ")
    (root / "campaign.toml").write_text(entry)
    (rec,) = run_ingest(root, tmp_path / "c.h5").damper_records
    assert rec.segments[0].frequency_hz == pytest.approx(2.5, rel=1e-3)


def _stepped_sines(tmp_path: Path, levels=(0.5, 1.0)) -> Path:
    """One file per level holding three sines one after the other (a stepped-sine
    characterisation), rest between them; the manifest names each segment's case."""
    root = tmp_path / "steps"
    root.mkdir()
    steps = ((0.010, 1.0), (0.005, 2.0), (0.002, 5.0))
    text = ['[campaign]\nname = "steps"\n']
    for level in levels:
        parts, sched, t0 = [], [], 0.0
        for amp, freq in steps:
            n = int(6 * FS / freq)
            x = np.concatenate(
                [np.zeros(int(FS)), amp * np.sin(2 * np.pi * freq * np.arange(n) / FS)]
            )
            parts.append(x)
            sched.append([t0 + 0.5, t0 + x.size / FS])
            t0 += x.size / FS
        x = np.concatenate(parts)
        name = f"steps_{level:g}A"
        _write_csv(root / f"{name}.csv", np.arange(x.size) / FS, x, _force(x, FS, level))
        text.append(
            f'[[damper_test]]\nname = "{name}"\nfile = "{name}.csv"\nformat = "csv"\n'
            'force_channel = "force"\ndisplacement_channel = "displacement"\n'
            f'displacement_scale = 0.001\nsegmentation = "schedule"\nschedule_s = {sched}\n'
            f"currents_a = [{level}, {level}, {level}]\n"
            'cases = ["10mm_1Hz", "5mm_2Hz", "2mm_5Hz"]\n'
            "frequencies_hz = [1, 2, 5]\namplitudes_mm = [10, 5, 2]\n"
        )
    (root / "campaign.toml").write_text("\n".join(text))
    return root


def test_a_file_of_several_cases_at_one_level_gives_each_segment_its_case(tmp_path):
    from vscreen.pipeline.identify import read_damper_records

    root = _stepped_sines(tmp_path)
    res = run_ingest(root, tmp_path / "c.h5")
    for rec in res.damper_records:
        assert [s.case for s in rec.segments] == ["10mm_1Hz", "5mm_2Hz", "2mm_5Hz"]
        assert [round(s.frequency_hz, 2) for s in rec.segments] == [1.0, 2.0, 5.0]
        assert [s.amplitude_m for s in rec.segments] == pytest.approx(
            [0.01, 0.005, 0.002], rel=5e-3
        )
        assert not [w for w in rec.warnings if "the manifest says" in w]
    groups = read_damper_records(tmp_path / "c.h5")
    assert {lv: sorted(r.name for r in recs) for lv, recs in groups.items()} == {
        0.5: ["10mm_1Hz", "2mm_5Hz", "5mm_2Hz"],
        1.0: ["10mm_1Hz", "2mm_5Hz", "5mm_2Hz"],
    }
    # the report's overlays draw each case at both levels (not the file's last one)
    from vscreen.reports.figures import _cases

    with h5py.File(tmp_path / "c.h5") as h5:
        assert {c: sorted(lv) for c, lv in _cases(h5)} == {
            c: [0.5, 1.0] for c in ("10mm_1Hz", "5mm_2Hz", "2mm_5Hz")
        }


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda t: t.replace('cases = ["10mm_1Hz", "5mm_2Hz", "2mm_5Hz"]\n', ""),
            "cases: name each",
        ),
        (
            lambda t: t.replace("amplitudes_mm = [10, 5, 2]", "amplitudes_mm = [10, 5]"),
            "one per segment",
        ),
        (
            lambda t: t.replace('"5mm_2Hz", "2mm_5Hz"]', '"5mm_2Hz", "5mm_2Hz"]'),
            "both record case '5mm_2Hz'",
        ),
        (lambda t: t + "frequency_hz = 2\n", "give frequency_hz or frequencies_hz, not both"),
    ],
    ids=["no-cases", "short-list", "case-twice", "both-frequencies"],
)
def test_per_segment_cases_errors(tmp_path, edit, message):
    root = _stepped_sines(tmp_path, levels=(0.5,))
    m = root / "campaign.toml"
    m.write_text(edit(m.read_text()))
    with pytest.raises(ManifestError, match=message):
        run_ingest(root, tmp_path / "c.h5")


# -- a rig's own CSV export: time stamps, one quantity in two units, other languages ------


def _dyno_export(path: Path, fs: float = 300.0) -> tuple[np.ndarray, np.ndarray]:
    """A damper dyno's Python logger as written (a real one's header): ISO time stamps
    rounded to the microsecond, each quantity in volts and in its unit, a temperature in
    C rising 1 C/s from 24.7 C; the piston rests 1 s at mid-stroke before and after 6
    cycles of 25 mm at 1.5 Hz."""
    t = np.arange(int(6 * fs)) / fs
    x = 0.025 * np.sin(2 * np.pi * 1.5 * t)
    x = np.concatenate([np.zeros(int(fs)), x, np.zeros(int(fs))]) + 0.0129
    f = _force(x - 0.0129, fs, 0.0) + 14.5
    t0 = datetime(2025, 11, 14, 19, 15, 18, 706515)
    stamps = [
        (t0 + timedelta(microseconds=round(1e6 * k / fs))).isoformat(" ") for k in range(x.size)
    ]
    rows = "".join(
        f"{s},{a / 198.4:.6f},{a:.4f},{b * 1e3 / 9.64:.6f},{b * 1e3:.4f},0.99,{c:.2f}\n"
        for s, a, b, c in zip(stamps, f, x, 24.7 + np.arange(x.size) / fs, strict=True)
    )
    path.write_text(
        "Timestamp,Force (V),Force (N),Displacement (V),Displacement (mm),"
        "Temperature (V),Temperature (C)\n" + rows
    )
    return x, f


def _dyno_manifest(file: str, force: str = "Force (N)") -> str:
    """The manifest of one :func:`_dyno_export` file, test ``t1``."""
    return (
        f'[campaign]\nname = "dyno"\n\n[[damper_test]]\nname = "t1"\nfile = "{file}"\n'
        f'force_channel = "{force}"\ndisplacement_channel = "Displacement (mm)"\n'
        'amplitude_mm = 25\nfrequency_hz = 1.5\nsegmentation = "file"\ncurrents_a = [0]\n'
    )


def test_a_dyno_export_with_time_stamps_and_two_units_per_quantity(tmp_path):
    root = tmp_path / "dyno"
    root.mkdir()
    x, _ = _dyno_export(root / "t1_s5_50psi.csv")
    manifest = _dyno_manifest("t1_s5_50psi.csv", force="Force")
    (root / "campaign.toml").write_text(manifest)
    with pytest.raises(RawFormatError, match=r"'Force' is in the file in several units "):
        run_ingest(root, tmp_path / "c.h5")
    manifest = manifest.replace('"Force"', '"Force (N)"')
    for channel, message in (
        ("Temperature (V)", r"temperature_channel 'Temperature \(V\)' is in 'V'; name a column"),
        ("Oil temperature", r"channel 'Oil temperature' not in the file"),
        ("Temperature", r"'Temperature' is in the file in several units"),
    ):
        (root / "campaign.toml").write_text(manifest + f'temperature_channel = "{channel}"\n')
        with pytest.raises((ManifestError, RawFormatError), match=message):
            run_ingest(root, tmp_path / "c.h5")
    (root / "campaign.toml").write_text(manifest + 'temperature_channel = "Temperature (C)"\n')
    res = run_ingest(root, tmp_path / "c.h5")
    (rec,) = res.damper_records
    (seg,) = rec.segments
    # the window's temperature: 24.7 C + 1 C/s from the file's start
    i0, i1 = seg.index
    assert seg.temperature_c == pytest.approx(24.7 + 0.5 * (i0 + i1 - 1) / 300, abs=0.01)
    ends = (24.7 + i0 / 300, 24.7 + (i1 - 1) / 300)
    assert seg.temperature_range_c == pytest.approx(ends, abs=0.01)
    assert rec.fs == pytest.approx(300.0, rel=1e-6)  # not the median of 3333 / 3334 us
    assert seg.frequency_hz == pytest.approx(1.5, rel=1e-4)
    assert seg.amplitude_m == pytest.approx(0.025, rel=2e-3)
    assert rec.raw.header["Started"] == "2025-11-14T19:15:18"
    assert "Temperature (C)" not in rec.raw.unusable
    with h5py.File(tmp_path / "c.h5") as h5:
        g = h5["damper_tests/t1"]
        assert g.attrs["started_at"] == "2025-11-14T19:15:18"
        assert g["raw/Temperature (C)"].attrs["unit"] == "degC"
        assert g["segments/00"].attrs["temperature_c"] == pytest.approx(seg.temperature_c)
        # the rest before and after (1 s each, 300 samples) is not in the window
        s = g["segments/00"].attrs
        assert 300 <= s["row_start"] < 300 + 300 // 1.5
        assert 2100 - 300 // 1.5 < s["row_stop"] <= 2100
    assert record_temperatures(tmp_path / "c.h5") == {0.0: {"t1": seg.temperature_c}}
    (summary,) = rec.summary(root).segments  # ingest --json
    assert (summary.temperature_c, summary.temperature_range_c) == (
        seg.temperature_c,
        seg.temperature_range_c,
    )


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (('"Force (N)"', '"Temperature (C)"'), r"force_channel '[^']+' is in 'C', not a force"),
        (('"Displacement (mm)"', '"Force (N)"'), r"displacement_channel '[^']+' is in 'N', not a"),
    ],
)
def test_a_channel_in_another_quantitys_unit_is_refused(tmp_path, edit, message):
    root = tmp_path / "dyno"
    root.mkdir()
    _dyno_export(root / "t1.csv")
    (root / "campaign.toml").write_text(_dyno_manifest("t1.csv").replace(*edit, 1))
    with pytest.raises(ManifestError, match=message):
        run_ingest(root, tmp_path / "c.h5")


def test_missing_temperatures_are_said_and_left_out_of_the_mean(tmp_path):
    root = tmp_path / "dyno"
    root.mkdir()
    _dyno_export(root / "t1.csv")
    lines = (root / "t1.csv").read_text().splitlines(True)
    for k in range(700, 710):  # the sensor dropped out for ten samples
        lines[k] = lines[k].rsplit(",", 1)[0] + ",\n"
    (root / "t1.csv").write_text("".join(lines))
    (root / "campaign.toml").write_text(
        _dyno_manifest("t1.csv") + 'temperature_channel = "Temperature (C)"\n'
    )
    (rec,) = run_ingest(root, tmp_path / "c.h5").damper_records
    (seg,) = rec.segments
    i0, i1 = seg.index
    kept = [24.7 + k / 300 for k in range(i0, i1) if not 699 <= k < 709]
    assert seg.temperature_c == pytest.approx(np.mean(kept), abs=0.01)
    assert any(f"10 of {i1 - i0} samples missing" in w for w in rec.warnings)


def test_inspect_shows_a_new_rigs_file_and_a_manifest_entry_that_ingests(tmp_path):
    root = tmp_path / "dyno"
    root.mkdir()
    _dyno_export(root / "t1_s5_50psi.csv")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "vscreen.cli.main",
            "inspect",
            str(root / "t1_s5_50psi.csv"),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    assert got["format"] == "csv" and got["samples"] == 2400
    assert got["sample_rate_hz"] == pytest.approx(300.0, rel=1e-6)
    assert got["started"] == "2025-11-14T19:15:18"
    assert (got["force_channel"], got["displacement_channel"]) == ("Force (N)", "Displacement (mm)")
    cols = {c["name"]: c for c in got["columns"]}
    assert cols["Displacement (mm)"]["si_unit"] == "m"
    assert cols["Displacement (mm)"]["maximum"] == pytest.approx(0.0379, abs=1e-4)
    assert (cols["Temperature (C)"]["si_unit"], cols["Temperature (C)"]["usable"]) == ("degC", "")
    assert got["temperature_channel"] == "Temperature (C)"  # not the volts beside it
    # the entry it proposes is a manifest that ingests as it stands
    (root / "campaign.toml").write_text('[campaign]\nname = "dyno"\n\n' + got["manifest"])
    (rec,) = run_ingest(root, tmp_path / "c.h5").damper_records
    (seg,) = rec.segments
    assert 25.7 < seg.temperature_c < 31.7
    assert seg.frequency_hz == pytest.approx(1.5, rel=1e-3)
    assert seg.amplitude_m == pytest.approx(0.025, rel=2e-3)
    proc = subprocess.run(
        [sys.executable, "-m", "vscreen.cli.main", "inspect", str(tmp_path / "none.csv")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


def test_inspect_reads_a_file_without_names_with_its_columns_and_proposes_them(tmp_path):
    from vscreen.pipeline.inspection import inspect_file

    root = _headerless(tmp_path, "")
    path = root / "5mm2Hz0A.txt"
    with pytest.raises(RawFormatError, match="holds numbers, not column names"):
        inspect_file(path)
    names = ("time (s)", "displacement (mm)", "velocity (mm/s)", "force (N)")
    got = inspect_file(path, columns=names)
    assert (got.force_channel, got.displacement_channel) == ("force", "displacement")
    assert (
        'columns = ["time (s)", "displacement (mm)", "velocity (mm/s)", "force (N)"]'
        in got.manifest
    )
    (root / "campaign.toml").write_text('[campaign]\nname = "pp"\n\n' + got.manifest)
    (rec,) = run_ingest(root, tmp_path / "c.h5").damper_records
    assert rec.segments[0].frequency_hz == pytest.approx(2.0, rel=1e-3)


_T = np.arange(40) / 100.0
"""A 100 Hz time base for the header variants below."""


@pytest.mark.parametrize(
    ("text", "kwargs", "time", "column", "value"),
    [
        (  # a European export: ; between columns, decimal commas, German names
            "Zeit [s];Weg [mm];Kraft [kN];Temperatur [°C]\n"
            + "".join(
                f"{a:.2f};{k:.1f};{0.5:.3f};21.5\n".replace(".", ",") for k, a in enumerate(_T)
            ),
            {},
            _T,
            "Kraft",
            500.0,
        ),
        (  # Spanish names, comma-separated
            "Tiempo (s),Desplazamiento (mm),Fuerza (N)\n"
            + "".join(f"{a:.2f},{k},7\n" for k, a in enumerate(_T)),
            {},
            _T,
            "Fuerza",
            7.0,
        ),
        (  # a US logger's quoted Date/Time, afternoon, inches and pounds-force
            '"Date/Time","Position (in)","Load (lbf)"\n'
            + "".join(f'"05/13/2022 05:00:00.{10 * k:03d} PM",1,1\n' for k in range(40)),
            {},
            _T,
            "Load",
            4.4482216152605,
        ),
        (  # ISO 8601 stamps in UTC
            "timestamp,x (mm),F (N)\n"
            + "".join(f"2024-03-01T10:00:00.{k:02d}0Z,1,2\n" for k in range(40)),
            {},
            _T,
            "F",
            2.0,
        ),
        (  # a time of day alone, across midnight
            "Time,x (mm),F (N)\n"
            + "".join(f"23:59:59.{800 + 10 * k:03d},1,2\n" for k in range(20))
            + "".join(f"00:00:00.{10 * k:03d},1,2\n" for k in range(20)),
            {},
            _T,
            "F",
            2.0,
        ),
        (  # a damper dyno's export (Roehrig): seconds, inches, pounds, in/sec, deg F
            "Time (sec),Displacement (in),Force (lbs),Velocity (in/sec),Temperature (F)\n"
            + "".join(f"{a:.2f},1,2,0.5,85\n" for a in _T),
            {},
            _T,
            "Force",
            2 * 4.4482216152605,
        ),
        (  # a European test machine's decanewtons
            "Zeit (s);Weg (mm);Kraft (daN)\n" + "".join(f"{a:.2f};1;3\n" for a in _T),
            {},
            _T,
            "Kraft",
            30.0,
        ),
        (  # no time column: the manifest's rate
            "x (mm),F (N)\n" + "".join("1,3\n" for _ in range(40)),
            {"sample_rate_hz": 100.0},
            _T,
            "F",
            3.0,
        ),
        (  # no time column: the rate its header states
            "DAQ export\nSampling Interval: 10 ms\nx (mm),F (N)\n"
            + "".join("1,3\n" for _ in range(40)),
            {},
            _T,
            "F",
            3.0,
        ),
        (  # a time column of another name, in milliseconds
            "Running (ms),x (mm),F (N)\n" + "".join(f"{10 * k},1,3\n" for k in range(40)),
            {"time_column": "Running"},
            _T,
            "F",
            3.0,
        ),
        (  # MTS TestSuite: quoted, a title, the units on a line of their own
            '"Data Acquisition 1"\n"Time","Axial Displacement","Axial Force","Count"\n'
            '"sec","mm","kN","segments"\n'
            + "".join(f'"{a:.3f}","{k}","0.5","{k}"\n' for k, a in enumerate(_T)),
            {},
            _T,
            "Axial Force",
            500.0,
        ),
        (  # MTS 793 specimen.dat: a preamble, tabs, the units under the names
            "Data Acquisition: rig 2\nTime: 10:00\n\nTime\tAxial Force\tAxial Displacement\n"
            "Sec\tlbf\tin\n" + "".join(f"{a:.4f}\t1\t{k}\n" for k, a in enumerate(_T)),
            {},
            _T,
            "Axial Force",
            4.4482216152605,
        ),
    ],
    ids=[
        "decimal-comma",
        "spanish",
        "us-date-time",
        "iso-utc",
        "clock-midnight",
        "dyno-lbs",
        "decanewton",
        "rate",
        "header-rate",
        "named",
        "mts-testsuite",
        "mts-793",
    ],
)
def test_rig_csv_variants_read_their_time_and_units(tmp_path, text, kwargs, time, column, value):

    path = tmp_path / "rig.csv"
    path.write_text(text, encoding="utf-8")
    raw = read_raw(path, **kwargs)
    np.testing.assert_allclose(raw.time, time, rtol=0, atol=1e-9)
    np.testing.assert_allclose(raw.columns[column], value, rtol=1e-12)


@pytest.mark.parametrize(
    ("encoding", "newline"),
    [("utf-8-sig", "\n"), ("cp1252", "\r\n"), ("utf-16", "\r\n"), ("utf-16-be", "\n")],
    ids=["excel-bom", "windows-1252", "utf-16", "utf-16-be"],
)
def test_text_files_read_in_the_encodings_windows_programs_write(tmp_path, encoding, newline):
    text = "Zeit (s);Weg (µm);Kraft (N);Temperatur (°C)\n" + "".join(
        f"{a:.2f};{k};3;21\n" for k, a in enumerate(_T)
    )
    data = text.replace("\n", newline).encode(encoding)
    if encoding == "utf-16-be":
        data = codecs.BOM_UTF16_BE + data
    path = tmp_path / "rig.csv"
    path.write_bytes(data)
    raw = read_raw(path)
    assert raw.units == {"Weg": "µm", "Kraft": "N", "Temperatur": "°C"}
    np.testing.assert_allclose(raw.columns["Temperatur"], 21.0)  # the ° read in each
    np.testing.assert_allclose(raw.time, _T, atol=1e-12)
    np.testing.assert_allclose(raw.columns["Weg"], 1e-6 * np.arange(_T.size), rtol=1e-12)
    assert raw.warnings == []  # in particular, the last line is not taken as truncated


@pytest.mark.parametrize(
    ("unit", "reading", "celsius"),
    [("C", 21.5, 21.5), ("°C", -3.0, -3.0), ("deg C", 40.0, 40.0), ("°F", 85.0, 29.444444),
     ("F", -40.0, -40.0), ("K", 300.0, 26.85), ("kelvin", 273.15, 0.0)],
)  # fmt: skip
def test_temperatures_are_read_in_celsius_whatever_unit_the_rig_writes(unit, reading, celsius):
    si, factor, offset = si_affine(unit)
    assert si == "degC"
    assert reading * factor + offset == pytest.approx(celsius, abs=1e-6)
    assert si_affine("mm") == ("m", 1e-3, 0.0)


def _workbook(path: Path, stamped: bool) -> np.ndarray:
    """A test machine's Excel export: a title and a blank row above the names, the
    record on its second sheet (time as seconds, or as date-time cells at 100 Hz)."""
    import openpyxl

    book = openpyxl.Workbook()
    book.active.title = "Summary"
    book.active.append(["Specimen", "MR damper 2"])
    ws = book.create_sheet("Test 1")
    ws.append(["Bluehill export, test 1"])
    ws.append([])
    ws.append(["Time" if stamped else "Time (s)", "Extension (mm)", "Load (kN)", "Note"])
    t0 = datetime(2026, 3, 1, 9, 30)
    x = np.round(5.0 * np.sin(2 * np.pi * 2.0 * _T), 6)
    for k, a in enumerate(_T):
        ws.append([t0 + timedelta(seconds=float(a)) if stamped else float(a), x[k], 0.5, None])
    ws["D5"] = "start"
    book.save(path)
    return x


@pytest.mark.parametrize("stamped", [False, True], ids=["seconds", "date-time cells"])
def test_an_excel_workbook_reads_its_sheet_as_a_table(tmp_path, stamped):
    path = tmp_path / "run.xlsx"
    x = _workbook(path, stamped)
    with pytest.raises(RawFormatError, match=r"no sheet 'Test 2' \(it has 'Summary', 'Test 1'\)"):
        read_raw(path, sheet="Test 2")
    with pytest.raises(RawFormatError, match=r"first sheet, 'Summary'.*sheet = "):
        read_raw(path)  # the first sheet holds no record
    raw = read_raw(path, sheet="Test 1")
    assert raw.format == "xlsx" and raw.header["sheet"] == "Test 1"
    assert raw.first_data_line == 4  # the sheet's row, for messages
    np.testing.assert_allclose(raw.time, _T, atol=2e-6)
    np.testing.assert_allclose(raw.columns["Extension"], 1e-3 * x, rtol=1e-12)
    np.testing.assert_allclose(raw.columns["Load"], 500.0)
    if stamped:
        assert raw.header["Started"] == "2026-03-01T09:30:00"


def test_a_notes_column_is_kept_and_refused_only_as_a_channel(tmp_path):
    from vscreen.pipeline.rawio import column_key

    path = tmp_path / "rig.csv"
    notes = {0: "start", 20: "cycle 5 ok"}  # a note on the first row too
    path.write_text(
        "Time (s),x (mm),F (N),Note\n"
        + "".join(f"{a:.2f},{k},3,{notes.get(k, '')}\n" for k, a in enumerate(_T))
    )
    raw = read_raw(path)
    np.testing.assert_allclose(raw.columns["x"], 1e-3 * np.arange(_T.size))
    assert raw.warnings == [
        "rig.csv: column 'Note' holds text (line 2: 'start'), not numbers; no channel may use it"
    ]
    with pytest.raises(RawFormatError, match=r"line 2: 'Note' is not a number: 'start'"):
        column_key(raw, "Note")


def test_an_old_xls_workbook_is_refused_with_what_to_do(tmp_path):
    path = tmp_path / "run.xls"
    path.write_bytes(b"\xd0\xcf\x11\xe0\xa1\xb1\x1a\xe1" + bytes(504))
    with pytest.raises(RawFormatError, match=r"Excel 97-2003 workbook .*save it as .xlsx or CSV"):
        read_raw(path)


def test_a_labview_lvm_file_reads_with_its_x_value_time(tmp_path):
    header = (
        "LabVIEW Measurement\t\nWriter_Version\t2\nSeparator\tTab\nDecimal_Separator\t.\n"
        "X_Columns\tOne\nDate\t2024/03/01\nTime\t10:00:00.000\n***End_of_Header***\t\n\t\n"
        "Channels\t2\t\nSamples\t40\t40\t\nX_Dimension\tTime\tTime\t\n"
        "X0\t0.0000000000000000E+0\t0.0000000000000000E+0\t\nDelta_X\t0.010000\t0.010000\t\n"
        "***End_of_Header***\t\t\t\nX_Value\tForce\tDisplacement\tComment\n"
    )
    rows = "".join(f"{a:.6f}\t{2 * k:.6E}\t{k:.6E}\n" for k, a in enumerate(_T))
    path = tmp_path / "a.lvm"
    path.write_text(header + rows)
    raw = read_raw(path)
    np.testing.assert_allclose(raw.time, _T, atol=1e-12)
    np.testing.assert_allclose(raw.columns["Force"], 2 * np.arange(_T.size))
    assert raw.format == "mts_text"


@pytest.mark.parametrize(
    ("text", "kwargs", "message"),
    [
        (
            "Timestamp,x (mm),F (N)\n2024-03-01 10:00:00.00,1,2\n2024-03-01 10:00:00.01,1,2\n"
            "2024-03-01 10:0x:00.02,1,2\n",
            {},
            r"line 4: time stamp '2024-03-01 10:0x:00.02' of column 'Timestamp' does not read",
        ),
        (
            "Timestamp,x (mm),F (N)\n2024-14-01 10:00,1,2\n2024-14-01 10:01,1,2\n",
            {},
            r"line 2: time stamp '2024-14-01 10:00' of column 'Timestamp' does not read",
        ),
        (
            "x (mm),F (N)\n1,2\n1,2\n",
            {},
            r"no time column .*time_column = .* or give sample_rate_hz",
        ),
        (
            "Running (ms),x (mm),F (N)\n0,1,2\n10,1,2\n",
            {"time_column": "Clock"},
            r"time_column 'Clock' is not a column of the file \(it has 'Running', 'x', 'F'\)",
        ),
    ],
)
def test_rig_csv_time_errors_name_the_line_or_the_fix(tmp_path, text, kwargs, message):

    path = tmp_path / "rig.csv"
    path.write_text(text)
    with pytest.raises(RawFormatError, match=message):
        read_raw(path, **kwargs)


hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    sep=st.sampled_from([" ", "   ", "\t", ",", ";"]),
    fmt=st.sampled_from(["{:15.7e}", "{:.6f}", "{:g}", "{:.10g}"]),
    lead=st.booleans(),
    values=st.lists(
        st.tuples(st.floats(-1e4, 1e4, allow_nan=False), st.floats(-1e4, 1e4, allow_nan=False)),
        min_size=2,
        max_size=30,
    ),
)
def test_headerless_numbers_read_back_whatever_the_separator(
    tmp_path_factory, sep, fmt, lead, values
):

    path = tmp_path_factory.mktemp("h") / "a.txt"
    pad = "  " if lead else ""
    rows = [(0.01 * k, a, b) for k, (a, b) in enumerate(values)]
    path.write_text("".join(pad + sep.join(fmt.format(c) for c in r) + "\n" for r in rows))
    raw = read_raw(path, "auto", ("time (s)", "displacement (mm)", "force (kN)"))
    want = np.array([[float(fmt.format(c)) for c in r] for r in rows])
    np.testing.assert_allclose(raw.time, want[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(raw.columns["displacement"], 1e-3 * want[:, 1], rtol=1e-12)
    np.testing.assert_allclose(raw.columns["force"], 1e3 * want[:, 2], rtol=1e-12)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    fmt=st.sampled_from(
        [
            "%Y-%m-%d %H:%M:%S.%f",
            "%Y-%m-%dT%H:%M:%S.%f",
            "%m/%d/%Y %I:%M:%S.%f %p",
            "%d.%m.%Y %H:%M:%S.%f",
            "%H:%M:%S.%f",
        ]
    ),
    start=st.datetimes(min_value=datetime(2000, 1, 1), max_value=datetime(2030, 12, 31)),
    fs=st.sampled_from([100.0, 300.0, 1000.0, 1024.0]),
    n=st.integers(2, 200),
    sep=st.sampled_from([",", ";", "\t"]),
)
def test_time_stamps_read_back_as_seconds_whatever_their_form(
    tmp_path_factory, fmt, start, fs, n, sep
):

    path = tmp_path_factory.mktemp("ts") / "a.csv"
    stamps = [start + timedelta(microseconds=round(1e6 * k / fs)) for k in range(n)]
    rows = "".join(f"{s.strftime(fmt)}{sep}{k}{sep}1\n" for k, s in enumerate(stamps))
    path.write_text(f"Timestamp{sep}x (mm){sep}F (N)\n" + rows)
    raw = read_raw(path)
    want = np.array([(s - stamps[0]).total_seconds() for s in stamps])
    np.testing.assert_allclose(raw.time, want, rtol=0, atol=1e-9)
    np.testing.assert_allclose(raw.columns["x"], 1e-3 * np.arange(n), rtol=1e-12)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    fs=st.sampled_from([100.0, 300.0, 512.0, 1000.0, 2048.0, 3004.8]),
    start=st.floats(0.0, 200.0),
    n=st.integers(50, 3000),
    digits=st.integers(5, 8),
)
def test_times_printed_to_significant_digits_read_back_or_are_refused(
    tmp_path_factory, fs, start, n, digits
):
    # a regular record whose times a writer printed with %g: read as its regular samples
    # where the coarsest printed digit is within 5 sample steps, else refused: never
    # read with a step that is not the record's
    path = tmp_path_factory.mktemp("sig") / "a.csv"
    t = start + np.arange(n) / fs
    path.write_text(
        "t,x (mm),F (N)\n" + "".join(f"{a:.{digits}g},{k},1\n" for k, a in enumerate(t))
    )
    coarsest = 10.0 ** (np.floor(np.log10(t[-1])) - digits + 1)
    try:
        raw = read_raw(path)
    except RawFormatError as exc:
        assert coarsest > 0.2 / fs, exc  # refused only where a gap could hide in a digit
        return
    # regularised (within 0.6 of a digit), or as printed: two roundings, a digit at most
    np.testing.assert_allclose(raw.time - raw.time[0], t - t[0], rtol=0, atol=1.01 * coarsest)
    np.testing.assert_allclose(np.diff(raw.time), 1 / fs, rtol=0, atol=1.01 * coarsest)


# -- MATLAB MAT-files ---------------------------------------------------------------------


def _mat73(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """A MAT-file v7.3 as MATLAB writes one: HDF5 behind a 512-byte MATLAB header,
    every array stored transposed (column-major)."""
    with h5py.File(path, "w", userblock_size=512) as h5:
        for k, a in arrays.items():
            h5[k] = np.atleast_2d(a).T if a.ndim == 1 else a.T
    head = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Thu Dec 17 2026 HDF5 schema 1.00 ."
    head = head.ljust(116, b" ") + b"\0" * 8 + b"\x00\x02" + b"IM"
    with open(path, "r+b") as fh:
        fh.write(head.ljust(512, b"\0"))


def _mat_rig(tmp_path: Path, kind: str, extra: str = "") -> tuple[Path, np.ndarray]:
    """One 2 Hz, 5 mm record at 0 A as a MAT-file of ``kind``."""
    from scipy.io import savemat

    root = tmp_path / "mat"
    root.mkdir()
    t = np.arange(int(6 * FS)) / FS
    x = 0.005 * np.sin(2 * np.pi * 2.0 * t)
    f = _force(x, FS, 0.0)
    path = root / "rec.mat"
    if kind == "vectors":  # savemat writes 1-D arrays as 1xN rows
        savemat(path, {"t": t, "x_mm": 1e3 * x, "F": f, "gain": 2.5, "note": "bench 3"})
    elif kind == "struct":
        savemat(path, {"test": {"time": t, "disp": 1e3 * x, "force": f}, "other": np.ones(7)})
    elif kind == "matrix":  # a [time x force] matrix, N x 3, and a parameter matrix
        savemat(path, {"data": np.column_stack([t, 1e3 * x, f]), "P": np.eye(3)})
    elif kind == "v73":
        _mat73(path, {"x_mm": 1e3 * x, "F": f})
    names = {
        "vectors": ("x_mm", "F"),
        "struct": ("test.disp", "test.force"),
        "matrix": ("displacement", "force"),
        "v73": ("x_mm", "F"),
    }[kind]
    (root / "campaign.toml").write_text(
        '[campaign]\nname = "mat"\n\n[[damper_test]]\nname = "rec"\nfile = "rec.mat"\n'
        f'displacement_channel = "{names[0]}"\nforce_channel = "{names[1]}"\n'
        "displacement_scale = 0.001\namplitude_mm = 5\nfrequency_hz = 2\n"
        'segmentation = "file"\ncurrents_a = [0]\n' + extra
    )
    return root, x


@pytest.mark.parametrize(
    ("kind", "extra"),
    [
        ("vectors", ""),
        ("struct", ""),
        ("matrix", 'columns = ["time (s)", "displacement", "force (N)"]\n'),
        ("v73", "sample_rate_hz = 100\n"),
    ],
)
def test_mat_files_of_every_kind_read_as_their_records(tmp_path, kind, extra):
    root, x = _mat_rig(tmp_path, kind, extra)
    res = run_ingest(root, tmp_path / "c.h5")
    rec = res.damper_records[0]
    assert rec.raw.format == "mat" and rec.fs == pytest.approx(FS)
    (seg,) = rec.segments
    assert seg.amplitude_m == pytest.approx(0.005, rel=5e-3)
    assert seg.frequency_hz == pytest.approx(2.0, rel=1e-3)
    if kind == "struct":  # a vector of another length is named, not silently dropped
        assert any("other (7)" in w for w in res.warnings)


@pytest.mark.parametrize(
    ("kind", "extra", "message"),
    [
        ("matrix", "", r"no vector variables, only matrices .*data \(600x3\).*columns = \["),
        ("matrix", 'columns = ["time (s)", "force (N)"]\n', "no matrix has that many"),
        ("matrix", 'columns = ["t (s)", "displacement", "force (N)"]\nmatrix = "P"\n', "is 3x3"),
        ("matrix", 'columns = ["t (s)", "d", "f"]\nmatrix = "Q"\n', "no variable 'Q'"),
        ("v73", "", r"no time variable \(t or time or tout\) and no sample_rate_hz"),
    ],
)
def test_mat_file_errors_say_what_to_write(tmp_path, kind, extra, message):
    root, _ = _mat_rig(tmp_path, kind, extra)
    with pytest.raises(RawFormatError, match=message):
        run_ingest(root, tmp_path / "c.h5")


def test_simulink_logs_read_by_their_own_names(tmp_path):
    """Simulink's To Workspace blocks: 'Array' vectors beside its time vector ``tout``
    (a shaking-table rig's dist and forc, in mm and N), and 'Structure With Time'."""
    from scipy.io import savemat

    root, x = _mat_rig(tmp_path, "vectors")
    t = np.arange(x.size) / FS
    f = _force(x, FS, 0.0)
    force = {
        "time": t,
        "signals": {"values": f, "dimensions": 1, "label": "F"},
        "blockName": "rig/To Workspace1",
    }
    savemat(root / "rec.mat", {"tout": t, "dist": 1e3 * x, "forc": force})
    m = root / "campaign.toml"
    text = m.read_text().replace('"x_mm"', '"dist"').replace('"F"', '"forc.signals.values"')
    m.write_text(text)
    rec = run_ingest(root, tmp_path / "c.h5").damper_records[0]
    assert rec.fs == pytest.approx(FS)
    assert rec.segments[0].amplitude_m == pytest.approx(0.005, rel=5e-3)


def test_one_time_value_matrix_per_signal_reads_as_one_record(tmp_path):
    """A shaking-table lab's own layout: dist1 = [t, x], forc1 = [t, F], each N x 2."""
    from scipy.io import savemat

    from vscreen.pipeline.inspection import inspect_file

    root, x = _mat_rig(tmp_path, "vectors")
    t = np.arange(x.size) / FS
    f = _force(x, FS, 0.0)
    savemat(
        root / "rec.mat",
        {"dist1": np.column_stack([t, 1e3 * x]), "forc1": np.vstack([t, f]), "Ts": 1 / FS},
    )
    seen = inspect_file(root / "rec.mat")
    assert (seen.displacement_channel, seen.force_channel) == ("dist1", "forc1")
    m = root / "campaign.toml"
    m.write_text(m.read_text().replace('"x_mm"', '"dist1"').replace('"F"', '"forc1"'))
    res = run_ingest(root, tmp_path / "c.h5")
    assert res.damper_records[0].fs == pytest.approx(FS)
    assert res.damper_records[0].segments[0].amplitude_m == pytest.approx(0.005, rel=5e-3)
    assert any("dist1, forc1 are [time, value] pairs" in w for w in res.warnings)
    # pairs whose times differ are not one record
    savemat(
        root / "rec.mat",
        {"dist1": np.column_stack([t, 1e3 * x]), "forc1": np.column_stack([t + 1.0, f])},
    )
    with pytest.raises(RawFormatError, match="no vector variables, only matrices"):
        run_ingest(root, tmp_path / "c.h5")


@pytest.mark.parametrize("v73", [False, True])
def test_a_mat_file_of_objects_and_text_says_what_it_holds(tmp_path, v73):
    from scipy.io import savemat

    root, _ = _mat_rig(tmp_path, "vectors")
    path = root / "rec.mat"
    if v73:  # text as uint16, an object as references into MATLAB's own #refs#
        _mat73(path, {})
        with h5py.File(path, "r+") as h5:
            h5["note"] = np.frombuffer("bench 3".encode("utf-16-le"), np.uint16)
            h5["note"].attrs["MATLAB_class"] = np.bytes_("char")
            h5["simout"] = np.array([[3707764736, 2, 1, 1, 1, 1]], np.uint32)
            h5["simout"].attrs["MATLAB_class"] = np.bytes_("timeseries")
            h5["#refs#/a"] = np.arange(10.0)
            h5["unused"] = np.array([0, 0], np.uint64)  # [] as MATLAB stores it
            h5["unused"].attrs["MATLAB_empty"] = np.uint8(1)
    else:
        savemat(path, {"note": "bench 3", "runs": np.array([[1.0, "x"]], dtype=object)})
    with pytest.raises(RawFormatError) as err:
        run_ingest(root, tmp_path / "c.h5")
    held = (
        "'note': text; 'simout': a MATLAB object (a timeseries?) only MATLAB can read"
        if v73
        else "'note': text; 'runs': a cell array"
    )
    assert f"no numeric variable in the MAT-file ({held}): in MATLAB, save" in str(err.value)


def test_a_file_that_is_not_a_mat_file_is_one_line(tmp_path):
    root, _ = _mat_rig(tmp_path, "vectors")
    (root / "rec.mat").write_bytes(b"MATLAB 5.0 MAT-file" + b"\x00" * 10)
    with pytest.raises(RawFormatError, match="not a readable MAT-file"):
        run_ingest(root, tmp_path / "c.h5")


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    kind=st.sampled_from(["vectors", "v73"]),
    cut=st.floats(0.0, 1.0),
    flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(1, 255)), max_size=6),
)
def test_damaged_mat_files_fail_in_one_line_or_read(tmp_path_factory, kind, cut, flips):
    from vscreen.model.errors import VscreenError

    tmp = tmp_path_factory.mktemp("m")
    root, _ = _mat_rig(tmp, kind, "sample_rate_hz = 100\n" if kind == "v73" else "")
    path = root / "rec.mat"
    data = bytearray(path.read_bytes())
    for pos, bits in flips:
        data[int(pos * (len(data) - 1))] ^= bits
    path.write_bytes(bytes(data[: max(1, int(cut * len(data)))]) if cut < 0.98 else bytes(data))
    try:
        run_ingest(root, tmp / "c.h5")
    except (VscreenError, OSError) as exc:
        assert "\n" not in str(exc).strip() and "Traceback" not in str(exc)


# -- a second rig, end to end ---------------------------------------------------------------


def _spencer_at(volts: float) -> SpencerParams:
    """A voltage-driven damper unlike the UTFSM one (rate-dependent, Spencer's class)."""
    a = 1 / 2e-4
    return SpencerParams(
        current=volts,
        alpha=300 + 500 * volts,
        c0=1500 + 2500 * volts,
        k0=400.0,
        c1=2e4 + 8e4 * volts,
        k1=0.0,
        A=a,
        gamma=a / 2,
        beta=a / 2,
    )


def _rig_force(volts, x, fs, rng):
    f = damper_response(_spencer_at(volts), x, np.gradient(x, 1 / fs), 1 / fs)
    return f + 0.01 * np.max(np.abs(f)) * rng.standard_normal(f.size)


def _second_rig(root: Path) -> tuple[Path, Path]:
    """Training campaign and held-out records of a rig unlike the UTFSM one, each
    file as another program writes it: sines at 1-12 Hz one level per dyno CSV (ms
    stamps at 512 Hz, two units per quantity, an oil temperature in C); a chirp at
    every level in one cp1252 German export with a measured voltage channel; random
    histories at 2.25 V (between levels) and 3 V on two sheets of a workbook."""
    import openpyxl
    from scipy.signal import butter, lfilter, sosfiltfilt

    rng = np.random.default_rng(2026)
    camp, held = root / "camp", root / "held"
    camp.mkdir(parents=True)
    held.mkdir()
    levels = (0.0, 1.5, 3.0)
    man = ['[campaign]\nname = "rig2"\n']
    t0 = datetime(2026, 12, 1, 10, 0, 0)
    for amp, freq in ((0.010, 1.0), (0.003, 4.0), (0.001, 12.0)):
        fs = 512.0
        n = int(8 * fs / freq) if freq < 4 else int(3 * fs)
        t = np.arange(int(1.6 * fs) + n) / fs
        on = (t > 0.8) & (t < 0.8 + n / fs)
        x = np.where(on, amp * np.sin(2 * np.pi * freq * (t - 0.8)), 0.0)
        for v in levels:
            f = _rig_force(v, x, fs, rng)
            name = f"s{amp * 1e3:g}mm{freq:g}Hz_{v:g}V"
            rows = "".join(
                f"{(t0 + timedelta(seconds=float(a))).isoformat(' ', 'milliseconds')},"
                f"{b / 500:.5f},{b:.2f},{(c * 1e3 + 20) / 5:.5f},{c * 1e3 + 20:.4f},23.1\n"
                for a, b, c in zip(t, f, x, strict=True)
            )
            (camp / f"{name}.csv").write_text(
                "Timestamp,Force (V),Force (N),Position (V),Position (mm),Oil temp (C)\n" + rows
            )
            man.append(
                f'[[damper_test]]\nname = "{name}"\ncase = "{amp * 1e3:g}mm_{freq:g}Hz"\n'
                f'file = "{name}.csv"\nforce_channel = "Force (N)"\n'
                f'displacement_channel = "Position (mm)"\namplitude_mm = {amp * 1e3:g}\n'
                f'frequency_hz = {freq:g}\nsegmentation = "file"\ncontrol = "voltage_v"\n'
                f"voltages_v = [{v:g}]\n"
            )
            t0 += timedelta(minutes=3)
    fs = 1000.0
    tt = np.arange(int(10 * fs)) / fs
    chirp = np.sin(2 * np.pi * (0.5 * tt + 0.375 * tt**2))
    chirp *= 0.004 * np.clip(tt / 0.5, 0, 1) * np.clip((10 - tt) / 0.5, 0, 1)
    rest = np.zeros(int(1.5 * fs))
    xs = [np.concatenate([rest, chirp, rest]) for _ in levels]
    f = np.concatenate([_rig_force(v, x, fs, rng) for v, x in zip(levels, xs, strict=True)])
    x = np.concatenate(xs)
    u = np.repeat(levels, xs[0].size)
    a = np.exp(-1 / (0.02 * fs))
    u = lfilter([1 - a], [1, -a], u) + rng.normal(0, 0.03, u.size)
    rows = "".join(
        f"{k / fs:.3f};{b * 1e3:.4f};{c / 1e3:.5f};{d:.3f}\n".replace(".", ",")
        for k, (b, c, d) in enumerate(zip(x, f, u, strict=True))
    )
    (camp / "chirp.txt").write_text(
        "Prüfstand 2 Export\nZeit [s];Weg [mm];Kraft [kN];Spannung [V]\n" + rows,
        encoding="cp1252",
    )
    man.append(
        '[[damper_test]]\nname = "chirp"\nfile = "chirp.txt"\nforce_channel = "Kraft"\n'
        'displacement_channel = "Weg"\nexcitation = "sweep"\nsegmentation = "current_channel"\n'
        'current_channel = "Spannung"\ncontrol = "voltage_v"\nvoltages_v = [0, 1.5, 3]\n'
    )
    (camp / "campaign.toml").write_text("\n".join(man))
    book = openpyxl.Workbook()
    book.active.title = "Summary"
    book.active.append(["Operator", "A. N. Other"])
    hm = ['[campaign]\nname = "rig2-held"\n']
    for v in (2.25, 3.0):
        fs = 500.0
        sos = butter(4, [0.2, 6.0], "bandpass", fs=fs, output="sos")
        xr = sosfiltfilt(sos, rng.standard_normal(int(20 * fs)))
        xr = 0.006 * xr / np.max(np.abs(xr[int(fs) :])) * np.clip(np.arange(xr.size) / fs, 0, 1)
        xr = np.concatenate([np.zeros(int(fs)), xr, np.zeros(int(fs))])
        fr = _rig_force(v, xr, fs, rng)
        ws = book.create_sheet(f"random {v:g} V")
        ws.append(["Random test", f"{v:g} V"])
        ws.append([])
        ws.append(["Time (s)", "Disp (mm)", "Load (kN)", "Comment"])
        for k in range(xr.size):
            ws.append(
                [k / fs, float(xr[k] * 1e3), float(fr[k] / 1e3), "start" if k == 10 else None]
            )
        hm.append(
            f'[[damper_test]]\nname = "random_{v:g}V"\ncase = "random"\nfile = "held.xlsx"\n'
            f'sheet = "random {v:g} V"\nforce_channel = "Load"\ndisplacement_channel = "Disp"\n'
            'excitation = "random"\nsegmentation = "file"\ncontrol = "voltage_v"\n'
            f"voltages_v = [{v:g}]\n"
        )
    book.save(held / "held.xlsx")
    (held / "campaign.toml").write_text("\n".join(hm))
    return camp, held


@pytest.mark.slow
def test_a_second_rig_from_its_own_files_to_a_prediction_of_records_it_never_saw(tmp_path):
    """Made for the purpose, not tuned on: every file of another rig reads; `auto` finds
    its (Spencer) class from cases at three rates; the fit predicts random histories at
    a level between the identified ones and at the top one within 4 %."""
    from vscreen.pipeline.identify import identify_damper
    from vscreen.pipeline.predict import predict_damper

    camp, held = _second_rig(tmp_path)
    res = run_ingest(camp, tmp_path / "camp.h5")
    assert len(res.damper_records) == 10 and not res.skipped
    chirp = next(r for r in res.damper_records if r.test.name == "chirp")
    assert [s.level for s in chirp.segments] == [0.0, 1.5, 3.0]
    fit = identify_damper(tmp_path / "camp.h5", model="auto")
    assert fit.model_class == "spencer"
    assert fit.level_unit == "V"
    alpha = [f.parameters["hysteretic_force"].value for f in fit.fits]
    assert alpha == pytest.approx([300.0, 1050.0, 1800.0], rel=0.03)
    # k0 (at most 12 N of force over these strokes) comes back 0.4-3x its truth, 4-10
    # residual standard errors off: the cases move it by 140-190 %, which flags it
    for f in fit.fits:
        k0 = f.parameters["k0"]
        assert not k0.determined and abs(k0.value - 400.0) < 2 * k0.case_stderr
        assert all(f.parameters[k].determined for k in ("hysteretic_force", "c0", "c1"))
    run_ingest(held, tmp_path / "held.h5")
    pred = predict_damper(tmp_path / "camp.h5", tmp_path / "held.h5")
    assert [r.level for r in pred.records] == [2.25, 3.0]
    assert max(r.nrmse for r in pred.records) < 0.04


def _unnamed(path: Path, channels: dict[str, np.ndarray], fs: float = FS) -> None:
    t = np.arange(next(iter(channels.values())).size) / fs
    cols = np.column_stack([t, *channels.values()])
    rows = "".join(",".join(f"{v:.6g}" for v in row) + "\n" for row in cols)
    path.write_text("time," + ",".join(channels) + "\n" + rows)


def test_roughness_of_a_sine_is_its_step_squared():
    from vscreen.model.signals import roughness

    t = np.arange(4000) / 1000.0
    step = 2 * np.pi * 3.0 / 1000.0
    assert roughness(np.sin(2 * np.pi * 3.0 * t)) == pytest.approx(step**2, rel=1e-3)
    assert math.isnan(roughness(np.ones(100)))


def test_inspect_tells_force_from_stroke_by_the_signals_and_only_where_they_differ(tmp_path):
    """Unnamed channels: the force (rougher, its reversals) and the displacement; a
    second smooth channel (a command) leaves the displacement to the user unless the
    force tells them apart, and a dashpot's force, as smooth as its stroke, leaves
    both."""
    from vscreen.pipeline.inspection import inspect_file

    t = np.arange(int(8 / 2.0 * FS)) / FS
    x = 0.005 * np.sin(2 * np.pi * 2.0 * t)
    f = _force(x, FS, 1.0)
    _unnamed(tmp_path / "two.csv", {"ch0": f, "ch1": 1e3 * x})  # mm
    got = inspect_file(tmp_path / "two.csv")
    assert (got.force_channel, got.displacement_channel) == ("ch0", "ch1")
    assert "frequency_hz = 2 " in got.manifest and "amplitude_mm = 4.99 " in got.manifest

    command = 0.005 * np.sin(2 * np.pi * 2.0 * (t + 0.004))
    _unnamed(tmp_path / "three.csv", {"ch0": x, "ch1": f, "ch2": command})
    got = inspect_file(tmp_path / "three.csv")
    assert (got.force_channel, got.displacement_channel) == ("ch1", "")
    assert 'displacement_channel = "?"' in got.manifest
    assert "ch0 or ch2: they move alike" in got.manifest or "ch2 or ch0" in got.manifest

    # a real-time hybrid test's command runs ahead of the piston (the actuator's lag):
    # the force opposes the piston's velocity more wholly than the command's
    fs = 1000.0
    t = np.arange(int(4 * fs)) / fs
    piston = 0.0011 * np.sin(2 * np.pi * 10.5 * t)
    _unnamed(
        tmp_path / "rths.csv",
        {
            "ch0": 1e3 * piston,
            "ch1": _force(piston, fs, 1.0),
            "ch2": 0.2 + 0.5 * np.sin(2 * np.pi * 10.5 * (t + 0.006)),
        },
        fs,
    )
    got = inspect_file(tmp_path / "rths.csv")
    assert (got.force_channel, got.displacement_channel) == ("ch1", "ch0")
    assert "the one whose velocity the force opposes most" in got.manifest

    v = np.gradient(x, 1 / FS)
    _unnamed(tmp_path / "dashpot.csv", {"ch0": 2000.0 * v, "ch1": x})
    got = inspect_file(tmp_path / "dashpot.csv")
    assert (got.force_channel, got.displacement_channel) == ("", "")
    assert "# name the force and displacement among: ch0, ch1" in got.manifest
