"""Parameter files (TOML): read with validation, write with units and provenance.

A file may give any subset of the keys; the rest keep Table 1's values::

    [screen]
    k_sx = 45000.0   # [N/m]

    [damper.ub]
    gamma = 1400.0

Unknown tables or keys, non-numbers, NaN, infinities and sign violations are
refused with one line that names the file and the dotted key.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from vscreen.model.params import ModelParams, ParameterError, validate
from vscreen.pipeline.atomic import atomic_write_text

__all__ = ["dumps", "load_params", "params_from_dict", "save_params"]


def params_from_dict(data: dict, base=None, prefix: str = ""):
    """Build a parameter record from nested dicts, over ``base`` (Table 1 by default)."""
    base = ModelParams() if base is None else base
    fields = {f.name: f for f in dataclasses.fields(base)}
    changes = {}
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if key not in fields:
            known = ", ".join(sorted(fields))
            raise ParameterError(f"{dotted}: unknown key (known here: {known})")
        current = getattr(base, key)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, dict):
                raise ParameterError(f"{dotted}: expected a table [{dotted}], got {value!r}")
            changes[key] = params_from_dict(value, current, dotted + ".")
        else:
            if isinstance(value, dict):
                raise ParameterError(f"{dotted}: expected a number, got a table")
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"{dotted}: expected a number, got {value!r}")
            changes[key] = float(value)
    out = dataclasses.replace(base, **changes)
    if not prefix:
        validate(out)
    return out


def load_params(path: str | os.PathLike) -> ModelParams:
    """Read and validate a TOML parameter file.

    Raises
    ------
    ParameterError
        One line naming the file and the offending key (or the TOML syntax error).
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParameterError(f"{path}: parameter file not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ParameterError(f"{path}: not valid TOML ({exc})") from None
    try:
        return params_from_dict(data)
    except ParameterError as exc:
        raise ParameterError(f"{path}: {exc}") from None


def _emit(obj, table: str, lines: list[str]) -> None:
    nested = []
    if table:
        lines.append(f"\n[{table}]")
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            nested.append((f.name, value))
            continue
        meta = f.metadata
        lines.append(f"{f.name} = {float(value)!r}  # [{meta['unit']}] {meta['source']}")
    for name, value in nested:
        _emit(value, f"{table}.{name}" if table else name, lines)


def dumps(params: ModelParams) -> str:
    """TOML text of every parameter, each line commented with its unit and source."""
    lines = ["# vscreen model parameters; SI units; defaults are Table 1 of the paper."]
    _emit(params, "", lines)
    return "\n".join(lines) + "\n"


def save_params(params: ModelParams, path: str | os.PathLike) -> None:
    """Write ``params`` as TOML (atomically: temp file then rename)."""
    validate(params)
    atomic_write_text(Path(path), dumps(params))
