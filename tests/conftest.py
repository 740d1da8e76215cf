"""Shared fixtures: simulations are expensive enough to run once per session."""

from __future__ import annotations

import functools
import shutil
import sys
from pathlib import Path

import pytest
import tomli_w

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from vscreen.model.params import ModelParams
from vscreen.model.simulator import Scenario, simulate, steady_state


@functools.cache
def run(kind: str = "full", control: str = "none", dalpha: float = 0.0, t_nominal: float = 20.0):
    """Simulate with Table 1 parameters (memoised: the results are immutable)."""
    sc = Scenario(kind=kind, control=control, dalpha=dalpha, t_nominal=t_nominal)
    result = simulate(ModelParams(), sc)
    return result, steady_state(result)


def _crop_log(path: Path, start: int = 0, stop: int | None = None) -> int:
    """A gzipped logger export at ``path`` cut to its data rows ``start:stop`` (a log
    begun late or stopped early), its header's Sample Count to match; the rows kept."""
    import gzip

    lines = gzip.open(path, "rt").read().splitlines()
    kept = lines[7:][start:stop]
    lines[4] = f"Sample Count:  {len(kept)}"
    with gzip.open(path, "wt") as fh:
        fh.write("\n".join(lines[:7] + kept) + "\n")
    return len(kept)


@pytest.fixture(scope="session")
def crop_log():
    """``crop_log(path, start, stop)``: a logger export cut to those data rows."""
    return _crop_log


@pytest.fixture(scope="session")
def sim():
    """The memoised simulation runner ``sim(kind, control, dalpha, t_nominal)``."""
    return run


@pytest.fixture(scope="session")
def paper_run():
    """The paper's 28-s scenario without dampers."""
    return run()


TWIN = Path(__file__).resolve().parents[1] / "sample_data" / "twin"


def _twin1(tmp_path: Path, edit=None, calibrated: bool = False) -> Path:
    """The twin's first screen run alone (fast), its manifest edited as a dict."""
    root = tmp_path / "twin1"
    shutil.copytree(TWIN, root, ignore=shutil.ignore_patterns("damper", "run2*", "run3*"))
    m = root / "campaign.toml"
    data = tomllib.loads(m.read_text())
    data["screen_run"] = data["screen_run"][:1]
    data.pop("damper_test", None)
    if calibrated:  # the twin's true calibration, as a lab's flip test would give it
        truth = tomllib.loads((root / "truth" / "truth.toml").read_text())["sensors"]
        for s in data["accelerometer"]:
            t = truth[s["id"]]
            s.update(
                calibration="calibrated",
                sensitivity_v_per_g=t["sensitivity_v_per_g"],
                zero_g_v=[t["zero_g_x_v"], t["zero_g_y_v"]],
            )
    shutil.rmtree(root / "truth")
    if edit:
        edit(data)
    m.write_text(tomli_w.dumps(data))
    return root


@pytest.fixture(scope="session")
def twin1():
    """``twin1(tmp_path, edit=None, calibrated=False)``: a campaign folder of the shipped
    twin's first screen run alone (no damper tests, no truth), ``edit(manifest_dict)``
    applied; with ``calibrated`` the sensors' true calibration in the manifest."""
    return _twin1
