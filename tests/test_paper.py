"""Tier 1: the paper's reported values (Sec. 3.3-4.4), reproduced with Table 1.

Tolerances: the paper's numbers are read off its figures (one or two digits)
and come from a MATLAB model whose few unprinted details (the motor's speed
threshold rounding, the exact geometry signs) shift them slightly; each
tolerance below is a little wider than that reading precision, and the
comment says what we measure.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vscreen.model.frequency import frequency_response
from vscreen.model.metrics import mse_ft, trajectory_ellipse

PI = math.pi


def test_nominal_frequency(paper_run):
    # paper: ~19.2 Hz (Sec. 3.3, Fig. 6); the motor/friction balance gives 19.37 Hz
    _, s = paper_run
    assert s.exciter_frequency_hz == pytest.approx(19.2, abs=0.3)


def test_start_up_reaches_nominal_speed_in_about_a_second(paper_run):
    # paper: "about 1 s after start-up ... reached the steady-state frequency"
    r, s = paper_run
    f = r.exciter_speed / (2 * math.pi)
    t_reach = r.t[np.argmax(f > 0.95 * s.exciter_frequency_hz)] - r.t_on
    assert 0.5 < t_reach < 2.0


def test_nominal_amplitudes_and_circular_trajectory(paper_run):
    # paper: ~1.8 mm in x and z, circular trajectory (Sec. 3.3, Fig. 11)
    _, s = paper_run
    assert s.amplitude_x_mm == pytest.approx(1.8, rel=0.1)
    assert s.amplitude_z_mm == pytest.approx(1.8, rel=0.1)
    assert s.j_tl < 0.1


def test_acceleration_amplitude(paper_run):
    # paper: trajectories of acceleration with amplitude close to 25 m/s^2 (Fig. 10)
    _, s = paper_run
    assert s.acceleration_amplitude_ms2 == pytest.approx(25.0, rel=0.15)


def test_run_down_time(paper_run):
    # paper: after switch-off, decreasing frequencies "which lasted about 5 s"
    _, s = paper_run
    assert s.run_down_s == pytest.approx(5.0, abs=1.5)


@pytest.fixture(scope="module")
def freq_response():
    return frequency_response(f_nominal=19.2)  # the paper's A_n (Table 1's model: 19.37 Hz)


def test_resonances(freq_response):
    # paper Sec. 3.4: 4.2 Hz (x_s), 4.6 Hz (z_s), 5.0 Hz (phi_s). With Table 1's
    # suspension heights both positive, x_s couples to phi_s and its peak sits
    # at ~3.85 Hz (see docs/model.md); hence the wider x tolerance.
    r = freq_response.resonance_hz
    assert r["x"] == pytest.approx(4.2, abs=0.4)
    assert r["z"] == pytest.approx(4.6, abs=0.2)
    assert r["phi"] == pytest.approx(5.0, abs=0.3)
    assert r["x"] < r["z"] < r["phi"]


def test_normalised_peaks(freq_response):
    # paper: peaks ~4.0 (x) and ~4.5 (z) relative to the amplitude at 19.2 Hz
    peaks = freq_response.normalised.max(axis=1)
    assert peaks[0] == pytest.approx(4.0, rel=0.2)
    assert peaks[1] == pytest.approx(4.5, rel=0.2)
    assert peaks[2] > peaks[1]


def test_constant_current_dampers(sim):
    # paper Sec. 4.1: 1 A lowers the nominal amplitude from 1.8 to ~1.2 (x) and ~1.6 mm (z);
    # 0 A leaves it about unchanged and damps the resonance passages.
    r0, s0 = sim()
    ra, sa = sim(control="0A")
    rb, sb = sim(control="1A")
    assert sb.amplitude_x_mm == pytest.approx(1.2, abs=0.2)
    assert sb.amplitude_z_mm == pytest.approx(1.6, abs=0.2)
    assert sb.amplitude_x_mm < sb.amplitude_z_mm
    assert sa.amplitude_x_mm == pytest.approx(s0.amplitude_x_mm, rel=0.05)
    assert sa.amplitude_z_mm == pytest.approx(s0.amplitude_z_mm, rel=0.05)

    def rundown_peak(r):
        sl = r.window(r.t_off, r.t[-1])
        x = r.X[sl, 0] - r.X[-1, 0]
        return np.abs(x).max()

    assert rundown_peak(ra) < 0.9 * rundown_peak(r0)
    assert rundown_peak(rb) < rundown_peak(ra)


@pytest.mark.parametrize("dalpha", [0.0, PI / 4, PI, 5 * PI / 4])
def test_active_control_linear_and_doubled(sim, dalpha):
    # paper Sec. 4.4, Fig. 22-23: linear trajectories, amplitude about doubled
    r, s = sim(kind="nominal", control="active", dalpha=dalpha, t_nominal=6.0)
    _, s0 = sim()
    sl = r.window(3.0, 6.0)
    major, minor, _ = trajectory_ellipse(r.X[sl, 0], r.X[sl, 1])
    assert minor / major < 0.05
    ratio = major / (1e-3 * s0.amplitude_x_mm)
    assert 1.7 < ratio < 2.3


@pytest.mark.parametrize(
    ("dalpha", "good"), [(-0.75 * PI, True), (0.25 * PI, True), (-PI, False), (0.0, False)]
)
def test_semi_active_linearity(sim, dalpha, good):
    # paper Fig. 26: J_TL ~0.8 at -3/4 pi and 1/4 pi, worst at -pi and 0
    _, s = sim(kind="nominal", control="semi", dalpha=dalpha, t_nominal=6.0)
    if good:
        assert s.j_tl >= 0.7
    else:
        assert s.j_tl <= 0.2


def test_semi_active_force_tracking_pattern(sim):
    # paper Table 2, Fig. 27-28: at -3/4 pi the horizontal dampers track (J_FT ~1),
    # the vertical ones only partly; at 1/4 pi the other way round.
    def errors(dalpha):
        r, s = sim(kind="nominal", control="semi", dalpha=dalpha, t_nominal=6.0)
        sl = r.window(3.0, 6.0)
        f = r.damper_force[sl]
        return [mse_ft(f[:, j, 0], f[:, j, 1]) for j in range(4)]

    e1 = errors(-0.75 * PI)
    e2 = errors(0.25 * PI)
    assert max(e1[0], e1[2]) < 0.1 < min(e1[1], e1[3])
    assert max(e2[1], e2[3]) < 0.1 < min(e2[0], e2[2])
