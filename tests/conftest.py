"""Shared fixtures: simulations are expensive enough to run once per session."""

from __future__ import annotations

import functools

import pytest

from vscreen.model.params import ModelParams
from vscreen.model.simulator import Scenario, simulate, steady_state


@functools.cache
def run(kind: str = "full", control: str = "none", dalpha: float = 0.0, t_nominal: float = 20.0):
    """Simulate with Table 1 parameters (memoised: the results are immutable)."""
    sc = Scenario(kind=kind, control=control, dalpha=dalpha, t_nominal=t_nominal)
    result = simulate(ModelParams(), sc)
    return result, steady_state(result)


@pytest.fixture(scope="session")
def sim():
    """The memoised simulation runner ``sim(kind, control, dalpha, t_nominal)``."""
    return run


@pytest.fixture(scope="session")
def paper_run():
    """The paper's 28-s scenario without dampers."""
    return run()
