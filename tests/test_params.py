"""Parameter records and TOML files: defaults, validation, round trip."""

from __future__ import annotations

import dataclasses as dc
import math
import sys

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib
from hypothesis import given, settings
from hypothesis import strategies as st

from vscreen.model.params import ModelParams, ParameterError, field_info, validate
from vscreen.pipeline.paramfile import dumps, load_params, params_from_dict, save_params


def test_defaults_are_table1():
    p = ModelParams()
    assert (p.screen.m_s, p.screen.I_s, p.screen.k_sx, p.screen.k_sz) == (
        102.6,
        14.78,
        44966.0,
        57094.0,
    )
    assert (p.motor.m_e, p.motor.r_e, p.motor.p_e, p.motor.f_alpha_m) == (32.4, 0.007, 1.25, 2.24)
    assert p.damper.lb.alpha == 211310.0 and p.damper.ub.gamma == 1351.0
    assert p.screen.l_sr == -0.35 and p.damper.l_mrr == -0.111
    assert p.motor.s_n == pytest.approx(0.067, abs=5e-4)
    assert field_info(type(p.screen), "k_sx")["unit"] == "N/m"


def _all_fields(obj, prefix=""):
    for f in dc.fields(obj):
        v = getattr(obj, f.name)
        if dc.is_dataclass(v):
            yield from _all_fields(v, f"{prefix}{f.name}.")
        else:
            yield prefix + f.name, f


def test_every_field_documents_unit_and_source():
    for key, f in _all_fields(ModelParams()):
        assert f.metadata.get("unit"), key
        assert f.metadata.get("source"), key


def test_round_trip(tmp_path):
    p = dc.replace(ModelParams(), screen=dc.replace(ModelParams().screen, k_sx=45001.5))
    path = tmp_path / "p.toml"
    save_params(p, path)
    assert load_params(path) == p
    assert "# [N/m]" in path.read_text()


def test_partial_file_keeps_table1(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text("[damper.ub]\ngamma = 1400\n")
    p = load_params(path)
    assert p.damper.ub.gamma == 1400.0 and p.damper.lb == ModelParams().damper.lb


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[screen]\nmass = 3.0\n", "screen.mass: unknown key"),
        ("[screnn]\nm_s = 3.0\n", "screnn: unknown key"),
        ("[screen]\nm_s = -1.0\n", "screen.m_s: must be > 0"),
        ("[screen]\nm_s = 0\n", "screen.m_s: must be > 0"),
        ("[motor]\nr_e = nan\n", "motor.r_e: must be finite"),
        ("[damper.lb]\nc = inf\n", "damper.lb.c: must be finite"),
        ('[screen]\nk_sx = "stiff"\n', "screen.k_sx: expected a number"),
        ("screen = 3\n", "screen: expected a table"),
        ("[numerics]\nsubsteps = 2.5\n", "substeps: must be a whole number"),
        ("[screen\n", "not valid TOML"),
    ],
)
def test_bad_files_name_the_key(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ParameterError) as err:
        load_params(path)
    assert message in str(err.value)
    assert str(path) in str(err.value)
    assert "\n" not in str(err.value)


def test_missing_file(tmp_path):
    with pytest.raises(ParameterError, match="not found"):
        load_params(tmp_path / "nope.toml")


@settings(max_examples=150, deadline=None)
@given(
    key=st.sampled_from([k for k, _ in _all_fields(ModelParams())]),
    value=st.floats(allow_nan=True, allow_infinity=True),
)
def test_any_value_is_accepted_or_refused_with_its_key(key, value):
    data: dict = {}
    node = data
    parts = key.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value
    try:
        p = params_from_dict(data)
    except ParameterError as exc:
        # a field's own rule names it; a rule across fields names a field of its table
        table = key.rpartition(".")[0]
        assert str(exc).startswith(key) or (table and str(exc).startswith(table + "."))
    else:
        validate(p)
        assert math.isfinite(value)
        assert tomllib.loads(dumps(p)) is not None
