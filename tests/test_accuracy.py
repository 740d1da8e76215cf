"""The compiled simulator against a tight-tolerance DOP853 reference of the same model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vscreen.model.params import ModelParams
from vscreen.model.reference import solve_reference
from vscreen.model.simulator import Scenario, simulate


@pytest.mark.slow
@pytest.mark.parametrize(
    ("control", "dalpha"), [("none", 0.0), ("1A", 0.0), ("semi", -0.75 * math.pi)]
)
def test_matches_dop853_reference(control, dalpha):
    sc = Scenario(control=control, dalpha=dalpha, t_nominal=1.0, t_rundown_max=2.0)
    p = ModelParams()
    res = simulate(p, sc)
    _, ref, _ = solve_reference(p, sc, float(res.t[-1]))
    d = res.X[:, :2] - ref[:, :2]
    scale = ref[:, :2] - ref[0, :2]
    rel = math.sqrt(np.mean(np.sum(d**2, axis=1)) / np.mean(np.sum(scale**2, axis=1)))
    assert rel <= 1e-4
    # the Bouc-Wen forces agree too, not only the displacements they produce
    if control != "none":
        f_ref = -p.damper.ub.gamma * ref[:, 12] - p.damper.ub.c * res.piston[:, 0, 1]
        f = res.damper_force[:, 0, 3]
        assert np.sqrt(np.mean((f - f_ref) ** 2)) <= 1e-3 * np.abs(f_ref).max()
