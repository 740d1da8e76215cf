"""The machine in the manifest (issue 12, section 1): what is known of a screen travels
from ``[machine]`` to identify, validate and the report; what is not says so."""

from __future__ import annotations

import dataclasses as dc
import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from vscreen.model.params import MACHINE_KEYS, ModelParams
from vscreen.pipeline.h5store import store_machine
from vscreen.pipeline.ingest import run_ingest
from vscreen.pipeline.manifest import ManifestError, load_manifest
from vscreen.pipeline.twin import write_twin
from vscreen.pipeline.validate import validation_params

TWIN = Path(__file__).resolve().parents[1] / "sample_data" / "twin"


def test_the_twin_describes_its_machine(tmp_path):
    m = load_manifest(TWIN)
    assert m.machine_warnings() == []
    assert m.machine_params == ModelParams()  # the shipped twin's screen is Table 1's
    heavy = dc.replace(ModelParams(), screen=dc.replace(ModelParams().screen, m_s=180.0))
    write_twin(tmp_path / "t", seed=3, params=heavy)
    m2 = load_manifest(tmp_path / "t")
    assert m2.machine["screen"]["m_s"] == 180.0 and m2.machine_params.screen.m_s == 180.0


def test_a_screen_campaign_without_a_machine_gets_one_warning(tmp_path, twin1):
    root = twin1(tmp_path, lambda d: d.pop("machine"))
    res = run_ingest(root, tmp_path / "c.h5")
    hits = [w for w in res.warnings if "no [machine] description" in w]
    assert len(hits) == 1 and not any(w.startswith("machine.") for w in res.warnings)
    with h5py.File(tmp_path / "c.h5", "r") as h5:
        assert hits[0] in json.loads(h5.attrs["warnings_json"])
    assert store_machine(tmp_path / "c.h5") == (ModelParams(), {})


def test_each_key_not_given_is_named(tmp_path, twin1):
    def partial(d):
        d["machine"] = {"screen": {"m_s": 150.0, "I_s": 20.0}}

    res = run_ingest(twin1(tmp_path, partial), tmp_path / "c.h5")
    missing = [w for w in res.warnings if w.startswith("machine.")]
    assert len(missing) == len(MACHINE_KEYS) - 2
    assert "machine.screen.l_er: Table 1 default (0.011 m), not measured" in missing
    params, given = store_machine(tmp_path / "c.h5")
    assert (params.screen.m_s, params.screen.I_s) == (150.0, 20.0)
    assert given == {"screen": {"m_s": 150.0, "I_s": 20.0}}


def test_the_stages_use_the_stores_machine(tmp_path, twin1):
    res = run_ingest(
        twin1(tmp_path, lambda d: d["machine"]["screen"].update(m_s=150.0)), tmp_path / "c.h5"
    )
    params, _, _ = validation_params(res.store)
    assert params.screen.m_s == 150.0
    table1 = ModelParams()
    assert validation_params(res.store, table1)[0].screen.m_s == table1.screen.m_s  # --params


def test_a_machine_file(tmp_path, twin1):
    root = twin1(tmp_path, lambda d: d.pop("machine"))
    (root / "screen.toml").write_text("[screen]\nm_s = 140.0\n")
    m = root / "campaign.toml"
    m.write_text('machine = "screen.toml"\n' + m.read_text())
    store = tmp_path / "c.h5"
    res = run_ingest(root, store)
    assert "screen.toml" in res.inputs
    assert store_machine(store)[0].screen.m_s == 140.0
    (root / "screen.toml").write_text("[screen]\nm_s = 141.0\n")
    assert not run_ingest(root, store).unchanged
    assert store_machine(store)[0].screen.m_s == 141.0


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["machine"]["screen"].update(m_s=-1.0), r"machine\.screen\.m_s"),
        (lambda d: d["machine"]["screen"].update(mass=1.0), r"machine\.screen\.mass: unknown"),
        (lambda d: d.update(machine="../outside.toml"), "machine: '../outside.toml' lies outside"),
        (lambda d: d.update(machine="absent.toml"), "machine: 'absent.toml' does not exist"),
    ],
)
def test_bad_machine_descriptions(tmp_path, edit, message, twin1):
    with pytest.raises(ManifestError, match=message):
        load_manifest(twin1(tmp_path, edit))


def test_the_report_marks_table1_defaults():
    from vscreen.reports.html import _machine_rows

    rows = {r["name"]: r for r in _machine_rows(ModelParams(), {"screen": {"m_s": 102.6}}, None)}
    assert rows["screen.m_s"]["source"] == "manifest [machine]"
    assert rows["screen.I_s"]["source"] == "Table 1 default, not measured"
    assert set(rows) == set(MACHINE_KEYS)


SCREENS = Path(__file__).resolve().parents[1] / "benchmarks" / "screens"


def test_a_sensor_layout_for_the_twin():
    from vscreen.pipeline.twin import load_layout

    layout = load_layout(SCREENS / "b_sensors.toml")
    assert [s.id for s in layout] == ["A", "B", "C"]
    assert layout[1].position_m == (0.20, -0.05) and layout[1].mount_angle_deg == 75.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[sensor]\nid = 'a'\n", "tables \\(unknown: sensor\\)"),
        ("", "one or more"),
        ("[[accelerometer]]\nid = 'a'\nmodel = 'ADXL325'\nposition_m = [0, 0]\n"
         "mount_angle_deg = 0\nchannel_x = 'C0'\n", "a layout gives only id, model"),
        ("[[accelerometer]]\nid = 'a'\nmodel = 'ADXL999'\nposition_m = [0, 0]\n"
         "mount_angle_deg = 0\n", "accelerometer\\[0\\].model: unknown sensor model"),
        ("[[accelerometer]]\nid = 'a'\nmodel = 'ADXL325'\nposition_m = [0]\n"
         "mount_angle_deg = 0\n", "position_m: expected \\[l, h\\]"),
        ("[[accelerometer]]\nid = 'a'\nmodel = 'ADXL325'\nposition_m = [0, 0]\n"
         "mount_angle_deg = 0\n", "at least two accelerometers"),
        (2 * "[[accelerometer]]\nid = 'a'\nmodel = 'ADXL325'\nposition_m = [0, 0]\n"
         "mount_angle_deg = 0\n", "the same id"),
        ("[[accelerometer]\n", "cannot read the sensor layout"),
    ],
)  # fmt: skip
def test_bad_sensor_layouts(tmp_path, text, message):
    from vscreen.pipeline.twin import load_layout

    path = tmp_path / "layout.toml"
    path.write_text(text)
    with pytest.raises(ManifestError, match=message):
        load_layout(path)


@pytest.fixture(scope="module")
def slow_screen(tmp_path_factory):
    """A twin of a screen whose exciter runs at about 15.6 Hz, not Table 1's 19.4 Hz
    (belt ratio 1.55 against 1.25), ingested; and its truth."""
    root = tmp_path_factory.mktemp("slow")
    p = ModelParams()
    params = dc.replace(p, motor=dc.replace(p.motor, p_e=1.55))
    write_twin(root / "raw", seed=7, params=params)
    store = root / "c.h5"
    run_ingest(root / "raw", store)
    return store, root / "raw" / "truth" / "truth.h5"


def test_a_slower_screens_trajectory_is_measured_below_its_own_frequency(slow_screen):
    """The paper's 18 Hz trajectory high-pass sits below its 19.2 Hz; a 15.6 Hz screen's
    is put as far below its own frequency. At 18 Hz its fundamental came out at 2 % and
    its J_TL 0.009 off the truth's (0.023 against 0.032); here within 0.004."""
    from vscreen.model.filters import highpass
    from vscreen.model.metrics import j_tl

    store, truth = slow_screen
    with h5py.File(store, "r") as h5, h5py.File(truth, "r") as tr:
        for name, g in h5["screen_runs"].items():
            s = json.loads(g.attrs["summary_json"])
            f0 = s["nominal_frequency_hz"]
            t = tr[f"screen_runs/{name}/t"][...]
            sl = (t >= s["window_s"][0]) & (t <= s["window_s"][1])
            assert f0 == pytest.approx(tr[f"screen_runs/{name}/exciter_hz"][sl].mean(), rel=0.01)
            assert 15.0 < f0 < 16.5
            hp = 18.0 * f0 / 19.2
            assert f"high-pass {round(hp, 2):g} Hz" in g.attrs["filters_trajectory"]
            assert f"{round(hp, 2):g} Hz" in g["averaged/x_a_18hz"].attrs["description"]
            x, z = (highpass(tr[f"screen_runs/{name}/{k}_a"][...], 1000.0, 4.0) for k in "xz")
            assert s["j_tl"] == pytest.approx(j_tl(x[sl], z[sl], 1000.0, f0), abs=0.004)


def test_the_paper_screens_trajectory_high_pass_is_the_papers():
    from vscreen.pipeline.screenrun import trajectory_filter

    assert trajectory_filter(19.37).highpass_hz == 18.0
    assert trajectory_filter(25.0).highpass_hz == 18.0
    assert trajectory_filter(12.0).highpass_hz == pytest.approx(11.25)


def test_the_frequency_grid_follows_the_screens_modes_and_speed():
    """Fig. 12's fine grid over a stiffer screen's resonances (Table 1's grid is fine over
    3-6.5 Hz, where this screen has none), and the grid past a faster screen's speed."""
    from vscreen.model.frequency import default_frequencies, natural_frequencies

    p = ModelParams()
    screen = dc.replace(p.screen, k_sx=4 * p.screen.k_sx, k_sz=4 * p.screen.k_sz)
    stiff = dc.replace(p, screen=screen)
    fn = natural_frequencies(stiff)
    assert fn[0] > 6.5
    f = default_frequencies(stiff)
    for fk in fn:
        near = f[np.abs(f - fk) < 1.0]
        assert np.allclose(np.diff(near), 0.05)
    assert default_frequencies(p, f_nominal=30.0).max() >= 39.0
    table1 = default_frequencies(p)
    assert table1.max() == 25.0
    assert np.allclose(np.diff(table1[(table1 >= 3) & (table1 <= 6.5)]), 0.05)


@pytest.mark.slow
def test_a_slower_screen_is_validated_at_its_own_nominal_point(slow_screen, tmp_path):
    """Fig. 12 normalised and Fig. 21 drawn at the validated model's nominal speed and
    amplitude, not at the paper's 19.2 Hz and 18.85 Hz / 1.8 mm."""
    import shutil

    from vscreen.pipeline.validate import run_validation

    store = tmp_path / "c.h5"
    shutil.copy(slow_screen[0], store)
    res = run_validation(store, fine_steps=8, frequencies=[3.0, 5.0, 15.0])
    nom = res.nominal
    assert 15.0 < nom["frequency_hz"] < 16.5
    # the passive run without dampers, 20 s of nominal operation, runs there too
    assert nom["frequency_hz"] == pytest.approx(res.passive["none"]["frequency_hz"], rel=0.002)
    assert nom["amplitude_x_mm"] == pytest.approx(res.passive["none"]["amplitude_x_mm"], rel=0.02)
    with h5py.File(store, "r") as h5:
        fr = h5["validation/frequency_response/none"]
        assert fr.attrs["f_nominal_hz"] == pytest.approx(nom["frequency_hz"])
        dd = h5["validation/dissipative_domain"].attrs
        assert dd["frequency_hz"] == pytest.approx(nom["frequency_hz"])
        amp = 0.5e-3 * (nom["amplitude_x_mm"] + nom["amplitude_z_mm"])
        assert dd["amplitude_m"] == pytest.approx(amp)


def _at_half_rate(src: Path, dst: Path) -> None:
    """The twin's screen runs as a 500 Hz logger exports them: every other sample (the
    first, with its DAQ Start, kept), numbered on, the header's interval, rate, count."""
    import gzip
    import shutil

    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("damper", "truth"))
    for path in sorted((dst / "screen").glob("*.csv.gz")):
        lines = gzip.open(path, "rt").read().splitlines()
        head, rows = lines[:7], lines[7:]
        kept = [",".join([f"{k + 1:10d}", *r.split(",")[1:]]) for k, r in enumerate(rows[::2])]
        rate = ["Sampling Interval:  0.002", "Sampling Rate:  500"]
        head[2:5] = [*rate, f"Sample Count:  {len(kept)}"]
        with gzip.open(path, "wt") as fh:
            fh.write("\n".join(head + kept) + "\n")
    man = dst / "campaign.toml"
    text = man.read_text().replace("sample_rate_hz = 1000.0", "sample_rate_hz = 500.0")
    man.write_text(text.split("[[damper_test]]")[0])


@pytest.mark.slow
def test_a_500_hz_logger_is_identified_at_its_own_rate(tmp_path):
    """Screen runs logged at 500 Hz: each is replayed at 500 Hz with 8 RK4 substeps
    (the default 0.25 ms step), where the fit refused them for not being Table 1's
    1 kHz; the suspension comes back as from the 1 kHz files."""
    from vscreen.model.params import at_sample_rate
    from vscreen.pipeline.identify import identify_screen

    assert at_sample_rate(ModelParams(), 500.0).numerics.substeps == 8.0
    assert at_sample_rate(ModelParams(), 2000.0).numerics.substeps == 2.0
    _at_half_rate(TWIN, tmp_path / "raw")
    store = tmp_path / "c.h5"
    run_ingest(tmp_path / "raw", store)
    res = identify_screen(store)
    assert {(f.params.fs, f.params.numerics.substeps) for f in res.runs.values()} == {(500.0, 8.0)}
    truth = ModelParams().screen
    for name in ("k_sx", "k_sz", "c_zs"):
        assert res.parameters[name].value == pytest.approx(getattr(truth, name), rel=0.01)
