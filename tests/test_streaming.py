"""Long runs: chunked simulation, streamed store, recording rate, compile notice."""

from __future__ import annotations

import math
import threading
import time

import h5py
import numpy as np
import pytest

from vscreen.model import simulator as sim
from vscreen.model.params import ModelParams, ParameterError
from vscreen.model.simulator import Scenario, simulate, simulate_chunks
from vscreen.pipeline.simulation import at_output_rate, run_simulation, write_simulation

FIELDS = ("t", "X", "qdd", "motor_torque", "damper_force", "piston", "p_bw")


@pytest.mark.parametrize(
    "sc",
    [
        Scenario(control="1A", t_nominal=2.0),  # stops at rest inside a chunk
        Scenario(kind="nominal", control="semi", dalpha=-0.75 * math.pi, t_nominal=2.5),
        Scenario(control="none", t_nominal=1.0, t_rundown_max=1.5),  # does not stop
    ],
    ids=["full-1A", "nominal-semi", "no-stop"],
)
def test_chunks_are_the_run_sample_for_sample(sc):
    whole = simulate(ModelParams(), sc)
    parts = [
        {k: getattr(p, k).copy() for k in FIELDS} | {"t_stop": p.t_stop, "warnings": p.warnings}
        for p in simulate_chunks(ModelParams(), sc, chunk_s=0.7)
    ]
    assert len(parts) > 2
    for k in FIELDS:
        joined = np.concatenate([p[k] for p in parts])
        assert np.array_equal(joined, getattr(whole, k), equal_nan=True), k
    assert parts[-1]["t_stop"] == whole.t_stop
    assert parts[-1]["warnings"] == whole.warnings
    assert all(p["t_stop"] is None for p in parts[:-1])


@pytest.mark.parametrize(
    "sc",
    [
        Scenario(control="1A", t_nominal=2.0),  # Spencer's y and the Bouc-Wen states carried
        Scenario(kind="nominal", control="semi", dalpha=-0.75 * math.pi, t_nominal=1.5),
    ],
    ids=["full-1A", "nominal-semi"],
)
def test_a_resumed_run_is_the_run_from_there(sc):
    whole = simulate(ModelParams(), sc)
    t = 1.2345
    part = simulate(ModelParams(), sc, start=whole.state_at(t))
    i = part.state_at(part.t[0]).i
    assert part.t[0] == pytest.approx(whole.t[i]) and abs(part.t[0] - t) <= 0.5e-3
    for k in FIELDS:
        assert np.array_equal(getattr(part, k), getattr(whole, k)[i:], equal_nan=True), k
    assert part.t_stop == whole.t_stop


def test_a_start_outside_the_scenario_is_refused():
    sc = Scenario(control="none", t_nominal=1.0, t_rundown_max=0.5)
    state = simulate(ModelParams(), sc).state_at(0.5)
    with pytest.raises(ParameterError, match="start"):
        simulate(ModelParams(), Scenario(kind="nominal", t_nominal=0.2), start=state)


def _datasets(path):
    out = {}
    with h5py.File(path) as h5:
        h5.visititems(
            lambda name, obj: (
                out.__setitem__(name, (obj[...], dict(obj.attrs)))
                if isinstance(obj, h5py.Dataset)
                else None
            )
        )
        attrs = {k: h5.attrs[k] for k in ("t_on_s", "t_off_s", "t_stop_s", "warnings_json")}
    return out, attrs


def test_streamed_store_equals_the_whole_one(tmp_path, monkeypatch):
    sc = Scenario(control="semi", dalpha=0.25 * math.pi, t_nominal=2.0)
    whole = run_simulation(scenario=sc, output=tmp_path / "whole.h5")
    streamed = run_simulation(scenario=sc, output=tmp_path / "stream.h5", keep=False, chunk_s=0.9)
    a, attrs_a = _datasets(tmp_path / "whole.h5")
    b, attrs_b = _datasets(tmp_path / "stream.h5")
    assert a.keys() == b.keys() and len(a) > 30
    for name in a:
        np.testing.assert_array_equal(a[name][0], b[name][0], err_msg=name)
        assert a[name][1] == b[name][1], name
    assert attrs_a == attrs_b
    assert streamed.summary == whole.summary
    assert streamed.samples == whole.samples == whole.result.t.size
    assert streamed.to_json()["duration_s"] == pytest.approx(whole.to_json()["duration_s"])


def test_streaming_keeps_only_the_summary_window(tmp_path):
    sc = Scenario(kind="nominal", t_nominal=30.0)
    run = run_simulation(scenario=sc, keep=False, chunk_s=5.0)
    assert run.samples == 30001
    assert run.result.t.size < 8000  # the 5-s window and its margins, not the run
    assert run.summary == run_simulation(scenario=sc).summary


def test_output_rate_keeps_the_step_and_decimates():
    p = at_output_rate(ModelParams(), 250.0)
    assert p.fs == 250.0 and p.numerics.substeps == 16.0
    full = simulate(ModelParams(), Scenario(kind="nominal", t_nominal=1.0))
    low = simulate(p, Scenario(kind="nominal", t_nominal=1.0))
    # same RK4 step: the 250 Hz record is every 4th sample of the 1 kHz one, up to
    # the round-off of a longer step loop
    np.testing.assert_allclose(low.X, full.X[::4], rtol=0, atol=1e-9)
    for bad in (3.0, 0.0, 10.0):  # not a divisor; nonsense; over 64 steps per sample
        with pytest.raises(ParameterError, match="output rate"):
            at_output_rate(ModelParams(), bad)


def test_load_kernels_says_so_only_when_it_takes_long(monkeypatch):
    calls = []
    assert sim.load_kernels(lambda: calls.append(1), after_s=5.0) < 5.0
    assert not calls
    real = sim.simulate

    def slow(*a, **k):
        time.sleep(0.3)
        return real(*a, **k)

    monkeypatch.setattr(sim, "simulate", slow)
    event = threading.Event()
    sim.load_kernels(lambda: (calls.append(1), event.set()), after_s=0.05)
    assert event.is_set() and calls == [1]


def test_write_simulation_still_writes_a_whole_result(tmp_path):
    r = simulate(ModelParams(), Scenario(kind="nominal", t_nominal=0.5))
    write_simulation(r, tmp_path / "r.h5")
    with h5py.File(tmp_path / "r.h5") as h5:
        assert h5["time"].shape == r.t.shape
        assert h5["dampers/front_horizontal"].attrs["axis"] == "x"
        assert h5["sensors/averaged"].attrs["l_m"] == r.params.l_a
