"""The machine in the manifest (issue 12, section 1): what is known of a screen travels
from ``[machine]`` to identify, validate and the report; what is not says so."""

from __future__ import annotations

import dataclasses as dc
import json
from pathlib import Path

import h5py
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
