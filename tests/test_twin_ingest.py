"""Tier 2 on the digital twin: the pipeline recovers what the simulation put in."""

from __future__ import annotations

import filecmp
import math
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from vscreen.model.signals import amplitude
from vscreen.pipeline.ingest import run_ingest
from vscreen.pipeline.manifest import ManifestError
from vscreen.pipeline.rawio import RawFormatError
from vscreen.pipeline.twin import write_twin

TWIN = Path(__file__).resolve().parents[1] / "sample_data" / "twin"


@pytest.fixture(scope="module")
def ingested(tmp_path_factory):
    return run_ingest(TWIN, tmp_path_factory.mktemp("s") / "twin.h5")


def _truth(name):
    with h5py.File(TWIN / "truth" / "truth.h5", "r") as h5:
        g = h5[f"screen_runs/{name}"]
        return {k: g[k][...] for k in g}


def test_recovers_averaged_displacements(ingested):
    """x_a, z_a within 5 % RMS of the simulated truth over the nominal phase."""
    assert len(ingested.screen_records) == 3
    for rec in ingested.screen_records:
        tr = _truth(rec.run.name)
        a, b = (int(round(v * rec.fs)) for v in rec.summary.window_s)
        for est, true in ((rec.disp_a[0], tr["x_a"]), (rec.disp_a[1], tr["z_a"])):
            t = true[a:b] - true[a:b].mean()
            e = est[a:b]
            assert np.sqrt(np.mean((e - t) ** 2)) <= 0.05 * np.sqrt(np.mean(t**2))


def test_recovers_nominal_frequency(ingested):
    for rec in ingested.screen_records:
        tr = _truth(rec.run.name)
        a, b = (int(round(v * rec.fs)) for v in rec.summary.window_s)
        assert rec.summary.nominal_frequency_hz == pytest.approx(
            tr["exciter_hz"][a:b].mean(), abs=0.05
        )


def test_phi_estimators(ingested):
    """The rigid-body fit within 15 %; Eq. (10) as printed is far off (it underestimates)."""
    for rec in ingested.screen_records:
        tr = _truth(rec.run.name)
        a, b = (int(round(v * rec.fs)) for v in rec.summary.window_s)
        period = int(round(rec.fs / rec.summary.nominal_frequency_hz))
        true = math.degrees(amplitude(tr["phi_s"][a:b] - tr["phi_s"][a:b].mean(), period))
        assert rec.summary.amplitude_phi_deg == pytest.approx(true, rel=0.15)
        err_fit = abs(rec.summary.amplitude_phi_deg / true - 1)
        err_eq10 = abs(rec.summary.amplitude_phi_eq10_deg / true - 1)
        assert err_fit < err_eq10


def test_nominal_window_detected_without_motor_times(ingested):
    rec = {r.run.name: r for r in ingested.screen_records}["run3"]
    assert rec.run.motor_on_s is None
    assert any("detected" in w for w in rec.summary.warnings)
    t0, t1 = rec.summary.window_s
    assert t1 - t0 > 15.0


def test_circular_trajectory_and_impulses(ingested):
    for rec in ingested.screen_records:
        assert rec.summary.j_tl < 0.15  # the single exciter's circle
        assert sum(sg.spikes.size for sg in rec.sensors) == 8  # the twin puts 2 per sensor


def test_twin_damper_records(ingested):
    names = [r.test.name for r in ingested.damper_records]
    assert names == ["15mm_1p5Hz", "5mm_6Hz", "2mm_20Hz"]
    with h5py.File(TWIN / "truth" / "truth.h5", "r") as h5:
        for rec in ingested.damper_records:
            assert [s.level for s in rec.segments] == [0.0, 1.0]
            g = h5[f"damper_tests/{rec.test.name}"]
            force = g["force"][...]
            for s in rec.segments:
                true = amplitude(force[slice(*s.index)], int(round(rec.fs / s.frequency_hz)))
                assert s.force_amplitude_n == pytest.approx(true, rel=0.03)


def test_same_seed_same_bytes(tmp_path):
    a = write_twin(tmp_path / "a", seed=5)
    b = write_twin(tmp_path / "b", seed=5)
    for fa, fb in zip(a.files, b.files, strict=True):
        assert filecmp.cmp(fa, fb, shallow=False), fa.name
    c = write_twin(tmp_path / "c", seed=6)
    assert not filecmp.cmp(a.files[0], c.files[0], shallow=False)


def test_shipped_twin_is_seed_0(tmp_path):
    fresh = write_twin(tmp_path / "t", seed=0)
    for f in fresh.files:
        rel = f.relative_to(tmp_path / "t")
        assert filecmp.cmp(f, TWIN / rel, shallow=False), rel


def test_the_twin_logs_at_the_parameters_fs(tmp_path):
    """A parameter file's ``fs`` is the twin's logger rate (it wrote 1 kHz whatever
    the file said): header, samples, manifest and truth at 500 Hz, which ingest
    reads at that rate; a rate under the sensors' filter is refused."""
    import dataclasses as dc
    import gzip

    from vscreen.model.params import ModelParams, ParameterError

    res = write_twin(tmp_path / "t", seed=0, params=dc.replace(ModelParams(), fs=500.0))
    head = gzip.open(tmp_path / "t" / "screen" / "run1.csv.gz", "rt").read().splitlines()
    assert head[2:4] == ["Sampling Interval:  0.002", "Sampling Rate:  500"]
    n_1k = int(gzip.open(TWIN / "screen" / "run1.csv.gz", "rt").read().splitlines()[4].split()[-1])
    assert int(head[4].split()[-1]) == (n_1k + 1) // 2
    assert "sample_rate_hz = 500.0" in (tmp_path / "t" / "campaign.toml").read_text()
    with h5py.File(tmp_path / "t" / "truth" / "truth.h5", "r") as h5:
        assert np.diff(h5["screen_runs/run1/t"][:3]) == pytest.approx([0.002, 0.002])
    rec = run_ingest(res.out_dir, tmp_path / "s.h5").screen_records[0]
    assert rec.fs == pytest.approx(500.0)
    assert rec.summary.nominal_frequency_hz == pytest.approx(19.37, abs=0.02)
    with pytest.raises(ParameterError, match="at least 200 Hz"):
        write_twin(tmp_path / "u", params=dc.replace(ModelParams(), fs=100.0))


def _copy(tmp_path, edit):
    root = tmp_path / "twin"
    shutil.copytree(TWIN, root, ignore=shutil.ignore_patterns("truth"))
    m = root / "campaign.toml"
    m.write_text(edit(m.read_text()))
    return root


@pytest.mark.parametrize(
    ("edit", "error", "message"),
    [
        (
            lambda t: t.replace('model = "ADXL325"', 'model = "ADXL999"', 1),
            ManifestError,
            r"accelerometer\[1\].model: unknown sensor model 'ADXL999'",
        ),
        (
            lambda t: t.replace("sample_rate_hz = 1000", "sample_rate_hz = 500", 1),
            ManifestError,
            "samples at 1000 Hz, the manifest's logger says 500 Hz",
        ),
        (
            lambda t: t.replace('channel_y = "CHANNEL7"', 'channel_y = "CHANNEL9"'),
            ManifestError,
            "channel 'CHANNEL9' \\(axis y\\) not in the file",
        ),
        (
            lambda t: t.replace('channel_y = "CHANNEL7"', 'channel_y = "CHANNEL6"'),
            ManifestError,
            "channel 'CHANNEL6' is assigned twice",
        ),
        (
            lambda t: t.replace("    3.3,\n", "    1.0,\n"),  # adc_range_v = [0, 3.3]
            RawFormatError,
            "outside the logger's range 0-1 V: wrong units",
        ),
        (
            lambda t: t.replace("supply_v = 3", "supply_v = 5", 1),
            ManifestError,
            "supply_v: 5 V is outside",
        ),
    ],
)
def test_bad_screen_manifests(tmp_path, edit, error, message):
    with pytest.raises(error, match=message):
        run_ingest(_copy(tmp_path, edit), tmp_path / "s.h5")


def test_a_rest_window_where_the_screen_moves_is_flagged(tmp_path, ingested):
    """rest_s over the nominal phase (a log begun running, its manifest copied from one
    begun at rest): the zero levels are a moving screen's; said, with the sensors'
    spread there, where ingest said nothing. The shipped twin's windows are at rest."""
    root = _copy(
        tmp_path, lambda t: t.replace("    0.0,\n    0.4,\n]", "    10.0,\n    10.4,\n]", 1)
    )
    res = run_ingest(root, tmp_path / "s.h5")
    hits = [w for w in res.warnings if "the screen is moving there" in w]
    assert len(hits) == 1 and hits[0].startswith("run1: rest_s [10.0, 10.4] s")
    assert "(S1 " in hits[0] and " g, S2 " in hits[0]
    assert not [w for w in ingested.warnings if "moving there" in w]


def _begin_running(root: Path, crop_log, cut: int = 4000) -> Path:
    """Run 1 of the campaign at ``root`` as a log begun ``cut`` samples in (4 s: the
    exciter at speed since 2 s); its path."""
    path = root / "screen" / "run1.csv.gz"
    crop_log(path, cut)
    return path


def test_a_log_begun_running_is_tapered_in_before_the_integration(tmp_path, ingested, crop_log):
    """The Eq. (8) filters ring after an abrupt start: x_a 3 mm off the truth in the
    first quarter second, 0.7 mm in the next, 0.16 mm in the third. Tapered in over
    0.25 s (and said), x_a is as near the truth from 0.25 s on as in the nominal phase;
    a log begun at rest is not tapered (the shipped twin's displacements unchanged)."""
    root = _copy(
        tmp_path, lambda t: t.replace("    0.0,\n    0.4,\n]", "    24.8,\n    25.3,\n]", 1)
    )
    _begin_running(root, crop_log)
    res = run_ingest(root, tmp_path / "s.h5")
    rec = res.screen_records[0]
    hits = [w for w in res.warnings if "with the screen moving" in w]
    assert len(hits) == 1 and hits[0].startswith("run1: the log begins with the screen moving")
    truth = _truth("run1")["x_a"][4000 : 4000 + rec.time.size]
    err = np.abs(rec.disp_a[0] - (truth - truth[2000:15000].mean()))
    assert err[250:2000].max() < 1e-4  # 0.055 mm; 0.054 mm in the nominal phase between impacts
    assert not [w for w in ingested.warnings if "with the screen moving" in w]


def test_inspect_proposes_a_screen_run_with_its_rest_window(tmp_path, crop_log):
    """``vscreen inspect`` on an accelerometer log proposed a damper test; now a screen
    run, its rest window before the start-up, or after the run-down for a log begun
    running, which ingests with the campaign's sensors and no rest-motion warning."""
    from vscreen.pipeline.inspection import inspect_file

    got = inspect_file(TWIN / "screen" / "run1.csv.gz")
    assert got.kind == "screen_run" and 0.0 <= got.rest_s[0] < got.rest_s[1] < 0.5
    assert "at rest before the start-up" in got.manifest and "19.37 Hz" in got.manifest
    bench = inspect_file(Path(__file__).parents[1] / "sample_data/mts_utfsm/raw/ME2mm5Hz.txt")
    assert bench.kind == "damper_test"
    assert inspect_file(TWIN / "screen" / "run1.csv.gz", kind="damper_test").kind == "damper_test"

    root = _copy(tmp_path, lambda t: t)
    path = _begin_running(root, crop_log)
    late = inspect_file(path)
    assert late.rest_s[0] > 20.0 and "the log begins with the screen running" in late.manifest
    entry = late.manifest.split("\n\n")[0].replace('"run1.csv.gz"', '"screen/run1.csv.gz"')
    man = root / "campaign.toml"
    man.write_text(man.read_text().split("[[screen_run]]")[0] + entry + "\n")
    res = run_ingest(root, tmp_path / "s.h5")
    assert not [w for w in res.warnings if "moving there" in w or "no rest window" in w]
    assert res.screen_records[0].summary.nominal_frequency_hz == pytest.approx(19.37, abs=0.01)


def test_flipped_axis_is_flagged(tmp_path):
    root = _copy(
        tmp_path,
        lambda t: t.replace('channel_y = "CHANNEL3"', 'channel_y = "CHANNEL3"\nsign_y = -1'),
    )
    with pytest.raises(ManifestError, match=r"accelerometer\[1\]: .*'S2' .*mirror image"):
        run_ingest(root, tmp_path / "s.h5")
