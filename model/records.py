"""Results as records: dataclasses that write and read their JSON from their own fields.

Every stage's result (and the fit records inside it) derives from
:class:`JsonRecord`: ``to_json()`` walks the dataclass fields, ``from_json()``
rebuilds the record from the field types, so the JSON a stage stores in the
campaign store and the object the next stage reads back cannot drift apart.
A field with ``metadata={"json": False}`` is left out (it must have a default).

Conversions: nested dataclasses become objects; tuples and lists, arrays; a
numpy array, nested lists; a ``Path``, a string; dictionary keys, strings
(``repr`` of a float key, so that it reads back exactly). Non-finite floats
are kept (Python's JSON writes them as ``NaN``/``Infinity``); the command line
turns them into ``null`` when it prints.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path

import numpy as np

__all__ = ["JsonRecord", "from_jsonable", "to_jsonable"]


def to_jsonable(obj):
    """A JSON-serialisable copy of ``obj`` (dataclass, mapping, sequence, array, scalar)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {
            f.name: to_jsonable(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if f.metadata.get("json", True)
        }
    if isinstance(obj, dict):
        return {_key(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _key(k) -> str:
    if isinstance(k, float):
        return repr(k)
    return str(k)


def _hints(cls: type) -> dict[str, object]:
    return typing.get_type_hints(cls)


def from_jsonable(tp, data):
    """Rebuild a value of type ``tp`` from what :func:`to_jsonable` wrote."""
    if data is None or tp is typing.Any:
        return data
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        kinds = [a for a in args if a is not type(None)]
        if len(kinds) == 1:
            return from_jsonable(kinds[0], data)
        # a union of records: the one whose fields are exactly the keys written
        for k in kinds:
            if dataclasses.is_dataclass(k) and isinstance(data, dict):
                if {f.name for f in dataclasses.fields(k) if f.init} == set(data):
                    return from_jsonable(k, data)
        return data
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        hints = _hints(tp)
        kwargs = {
            f.name: from_jsonable(hints[f.name], data[f.name])
            for f in dataclasses.fields(tp)
            if f.init and f.name in data
        }
        return tp(**kwargs)
    if origin is dict:
        kt, vt = args or (str, typing.Any)
        return {_parse_key(kt, k): from_jsonable(vt, v) for k, v in data.items()}
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(from_jsonable(args[0], v) for v in data)
        return tuple(from_jsonable(a, v) for a, v in zip(args, data, strict=True))
    if origin is list:
        (it,) = args or (typing.Any,)
        return [from_jsonable(it, v) for v in data]
    if tp is np.ndarray:
        return np.array(_nan_for_none(data), dtype=float)
    if tp is Path:
        return Path(data)
    if tp is float:
        return float(data)
    if tp is int:
        return int(data)
    return data


def _parse_key(kt, k: str):
    if kt is float:
        return float(k)
    if kt is int:
        return int(k)
    return k


def _nan_for_none(data):
    if isinstance(data, list):
        return [_nan_for_none(v) for v in data]
    return math.nan if data is None else data


class JsonRecord:
    """Mix-in for frozen dataclasses: ``to_json()`` and ``from_json()`` from the fields."""

    def to_json(self) -> dict:
        """The record as a JSON-serialisable dict, derived from its fields."""
        return to_jsonable(self)

    @classmethod
    def from_json(cls, data: dict):
        """The record that :meth:`to_json` wrote (fields left out take their defaults)."""
        return from_jsonable(cls, data)
