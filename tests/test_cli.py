"""The command line as a user meets it: subprocesses, stdout, exit codes."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import h5py
import numpy as np
import pytest

from vscreen.cli.main import parse_angle

VSCREEN = [sys.executable, "-m", "vscreen.cli.main"]

KEYS = {
    "exciter_frequency_hz",
    "amplitude_x_mm",
    "amplitude_z_mm",
    "amplitude_phi_deg",
    "acceleration_amplitude_ms2",
    "j_tl",
    "run_down_s",
}


def cli(*args, check=True):
    proc = subprocess.run([*VSCREEN, *args], capture_output=True, text=True, timeout=600)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("0", 0.0),
        ("-2.356", -2.356),
        ("pi", math.pi),
        ("-0.75pi", -0.75 * math.pi),
        ("-3/4pi", -0.75 * math.pi),
        ("pi/4", math.pi / 4),
        ("1/4*pi", math.pi / 4),
        ("-pi", -math.pi),
        ("45deg", math.pi / 4),
        ("-3/4 π", -0.75 * math.pi),
    ],
)
def test_parse_angle(text, value):
    assert parse_angle(text) == pytest.approx(value)


@pytest.mark.parametrize("text", ["", "pie", "3/0pi", "1e999", "nan", "--1"])
def test_parse_angle_rejects(text):
    with pytest.raises(ValueError, match="--dalpha"):
        parse_angle(text)


def test_simulate_json_is_one_record(tmp_path):
    out = tmp_path / "sim.h5"
    proc = cli("simulate", "--json", "-o", str(out))
    record = json.loads(proc.stdout)  # the whole stdout is one JSON document
    assert KEYS <= record.keys()
    assert record["run_down_s"] > 0
    assert 19.0 < record["exciter_frequency_hz"] < 19.6
    with h5py.File(out, "r") as h5:
        assert h5.attrs["kind"] == "simulation"
        assert h5["riddle/x_s"].attrs["unit"] == "m"
        assert h5["time"].shape == h5["riddle/x_s"].shape
        assert h5["riddle/x_s"].fletcher32
        assert "k_sx" in h5.attrs["params_toml"]
        assert np.isfinite(h5["riddle/z_s"][...]).all()
    assert not list(tmp_path.glob(".*.tmp"))  # the atomic write left no temp file


def test_simulate_nominal_semi_json(tmp_path):
    rec = json.loads(
        cli(
            "simulate",
            "--scenario",
            "nominal",
            "--t-nominal",
            "4",
            "--control",
            "semi",
            "--dalpha",
            "-0.75pi",
            "--json",
        ).stdout
    )
    assert rec["run_down_s"] is None
    assert rec["j_tl"] > 0.7


def test_simulate_with_params_and_plot(tmp_path):
    params = tmp_path / "p.toml"
    params.write_text("[screen]\nk_sz = 60000\n")
    proc = cli(
        "simulate",
        "--params",
        str(params),
        "--scenario",
        "nominal",
        "--t-nominal",
        "3",
        "--control",
        "1A",
        "--plot",
        str(tmp_path / "fig"),
    )
    assert "exciter frequency" in proc.stdout
    assert {p.name for p in (tmp_path / "fig").iterdir()} >= {"trajectory.png", "damper_forces.png"}


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["simulate", "--control", "2A"], "'2A' is not one of"),
        (["simulate", "--scenario", "half"], "'half' is not one of"),
        (["simulate", "--dalpha", "east"], "--dalpha: cannot read"),
        (["simulate", "--t-nominal", "-1"], "t_nominal: must be"),
        (["simulate", "--params", "/nonexistent/p.toml"], "not found"),
    ],
)
def test_user_errors_are_one_line(args, message):
    proc = cli(*args, check=False)
    assert proc.returncode != 0
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""


def test_every_commands_help_renders():
    """Each command's --help (where typer releases that do not fit their click and rich
    fail first: typer before 0.16 under click 8.2, 0.17 under rich 15), and the
    overview's one-line summaries are whole or cut to the width with '...' (click ends
    one at its first full stop: 'Simulate the screen (Sec.')."""
    from vscreen.cli.main import app

    overview = cli("--help").stdout
    commands = [c.name or c.callback.__name__.replace("_", "-") for c in app.registered_commands]
    listed = overview.split("Commands:")[1].splitlines()
    for name in commands:
        (line,) = [x for x in listed if x.split()[:1] == [name]]
        assert line.endswith("...") or line.count("(") == line.count(")"), line
        proc = cli(name, "--help")
        assert proc.stdout.startswith("Usage: ") and f" {name} [OPTIONS]" in proc.stdout
    # an argument's help is shown (typer before 0.26 leaves it out without rich markup)
    assert "Folder with campaign.toml and the raw files." in cli("ingest", "--help").stdout


def test_version_names_the_build_and_what_it_runs_on():
    from vscreen.pipeline.h5store import code_digest, vscreen_version

    first, second = cli("--version").stdout.splitlines()
    assert first == f"vscreen {vscreen_version()} (source {code_digest()[:12]})"
    assert second.startswith(f"Python {sys.version.split()[0]}; numpy {np.__version__}")


def test_bad_parameter_file_is_one_line(tmp_path):
    params = tmp_path / "p.toml"
    params.write_text("[screen]\nm_s = -3\n")
    proc = cli("simulate", "--params", str(params), check=False)
    assert proc.returncode == 2
    assert "screen.m_s: must be > 0" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_frequency_response_json():
    rec = json.loads(cli("frequency-response", "--json").stdout)
    assert set(rec["resonance_hz"]) == {"x", "z", "phi"}
    assert len(rec["normalised"]["x"]) == len(rec["frequency_hz"])
    assert 4.0 < rec["resonance_hz"]["z"] < 5.0
