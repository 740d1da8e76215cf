"""HDF5 helpers shared by every store vscreen writes (h5py).

Datasets are float64 (or the raw dtype), chunked, gzip-compressed with the
shuffle filter and a fletcher32 checksum, and carry ``unit`` and
``description`` attributes. Files are written to a temporary path and renamed
(:mod:`vscreen.pipeline.atomic`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import h5py
import numpy as np

from vscreen.model.errors import VscreenError

__all__ = [
    "StoreError",
    "file_sha256",
    "h5_key",
    "h5_name",
    "open_campaign",
    "open_existing",
    "read_record",
    "rewrite_group",
    "vscreen_version",
    "write_dataset",
]


class StoreError(VscreenError, OSError):
    """A store cannot be read or replaced; the message says which and why."""


def h5_key(name: str) -> str:
    """An HDF5 link name for a user's name (sensor id, run, channel): '/' would nest groups.

    Percent-encodes '%', '/' and a leading '.'; :func:`h5_name` reverses it.
    """
    key = name.replace("%", "%25").replace("/", "%2F")
    return "%2E" + key[1:] if key.startswith(".") else key


def h5_name(key: str) -> str:
    """The user's name behind an :func:`h5_key` link name."""
    return key.replace("%2E", ".").replace("%2F", "/").replace("%25", "%")


def vscreen_version() -> str:
    """Installed vscreen version, or 'unknown' when run from an uninstalled tree."""
    try:
        return version("vscreen")
    except PackageNotFoundError:  # pragma: no cover
        return "unknown"


def write_dataset(group: h5py.Group, name: str, data, unit: str, doc: str) -> h5py.Dataset:
    """Write one compressed, checksummed dataset with its unit and description."""
    data = np.ascontiguousarray(data)
    if data.dtype.kind == "f":
        data = data.astype(np.float64, copy=False)
    chunk = (min(max(data.shape[0], 1), 65536),) + data.shape[1:] if data.ndim else None
    ds = group.create_dataset(
        name,
        data=data,
        chunks=chunk if data.size else None,
        compression="gzip" if data.size else None,
        compression_opts=4 if data.size else None,
        shuffle=bool(data.size),
        fletcher32=bool(data.size),
    )
    ds.attrs["unit"] = unit
    ds.attrs["description"] = doc
    return ds


def file_sha256(path: Path) -> str:
    """SHA-256 of a file's bytes, read in chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def open_existing(path: Path) -> h5py.File | None:
    """Open an existing store read-only; None when there is none.

    Raises
    ------
    StoreError
        When the file is not readable HDF5 (corrupt, truncated) or another
        program holds it open for writing (HDF5's file lock).
    """
    if not path.exists():
        return None
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        text = str(exc).lower()
        if "lock" in text or "already open" in text:
            raise StoreError(
                f"{path}: the store is open in another program (HDF5 file lock); "
                "close it and run again"
            ) from None
        raise StoreError(
            f"{path}: not a readable HDF5 store (corrupt or truncated?); move it "
            "away or choose another --store"
        ) from None


@contextlib.contextmanager
def rewrite_group(store: Path, group: str, result, command: str):
    """Yield a fresh ``group`` of a copy of the store, then replace the store with it.

    The group gets the result's JSON record (``result.to_json()``), its
    warnings, the vscreen version and the command line as attributes. Atomic:
    an interrupted run leaves the store as it was; a re-run replaces the group.
    """
    store = Path(store)
    tmp = store.with_name(f".{store.name}.rewrite.tmp")
    shutil.copy2(store, tmp)
    try:
        with h5py.File(tmp, "a") as h5:
            if group in h5:
                del h5[group]
            g = h5.require_group(group)
            g.attrs.update(
                vscreen_version=vscreen_version(),
                command=command,
                json=json.dumps(result.to_json()),
                warnings_json=json.dumps(list(result.warnings)),
            )
            yield g
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, store)
    finally:
        if tmp.exists():
            tmp.unlink()


def open_campaign(store: Path) -> h5py.File:
    """Open a campaign store for reading, or raise one clear :class:`StoreError`."""
    h5 = open_existing(Path(store))
    if h5 is None:
        raise StoreError(f"{store}: no such store; run vscreen ingest first")
    if h5.attrs.get("kind") != "campaign":
        kind = h5.attrs.get("kind")
        h5.close()
        raise StoreError(f"{store}: not a campaign store (kind = {kind!r})")
    return h5


def read_record(h5: h5py.File, group: str, cls):
    """The result record a stage stored in ``group`` (``cls.from_json``); None when absent.

    Raises
    ------
    StoreError
        When the group's record cannot be read as ``cls`` (written by another
        vscreen version, or edited): the stage that writes it must run again.
    """
    if group not in h5 or "json" not in h5[group].attrs:
        return None
    try:
        return cls.from_json(json.loads(h5[group].attrs["json"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise StoreError(
            f"{h5.filename}: the {group} record cannot be read ({type(exc).__name__}: {exc}); "
            "it was written by another vscreen version: run that stage again"
        ) from None
