"""HDF5 helpers shared by every store vscreen writes (h5py).

Datasets are float64 (or the raw dtype), chunked, gzip-compressed with the
shuffle filter and a fletcher32 checksum, and carry ``unit`` and
``description`` attributes.

Every store is written to a temporary path that is then renamed
(:mod:`vscreen.pipeline.atomic`), through a file object that keeps a full
disk away from HDF5 (whose error path crashes the interpreter, exit 139):
a full disk is one :class:`StoreError`. Writers of a campaign store hold its lock
(``.<store>.lock``, :func:`store_lock`) and clean the temporary files that
killed runs left behind.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import glob
import hashlib
import importlib.util
import io
import json
import shutil
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import h5py
import numpy as np

from vscreen.model.errors import VscreenError, quote
from vscreen.pipeline.atomic import atomic_path
from vscreen.pipeline.interrupts import defer_interrupts_in, interrupts_outside_callbacks

__all__ = [
    "StoreError",
    "code_digest",
    "content_digest",
    "damper_segments",
    "level_of",
    "file_sha256",
    "h5_key",
    "h5_name",
    "input_warnings",
    "inputs_changed",
    "INPUTS_CHANGED",
    "current_warnings",
    "open_campaign",
    "machine_of",
    "open_existing",
    "read_record",
    "read_state",
    "rewrite_group",
    "store_lock",
    "store_machine",
    "store_state",
    "vscreen_version",
    "append_dataset",
    "build_label",
    "write_dataset",
    "write_store",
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


def level_of(attrs) -> float:
    """A damper segment's or fit's control level [A or V] (stores before levels: its
    current)."""
    return float(attrs["level"] if "level" in attrs else attrs["current_a"])


def damper_segments(h5: h5py.File):
    """(test group, case, segment) of every damper segment of an open store: the case
    is the segment's own (a file of several cases), else its test's (one file per level
    tied by ``case``), else, in stores before cases, the test's name."""
    for name, g in h5.get("damper_tests", {}).items():
        case = str(g.attrs["case"]) if "case" in g.attrs else h5_name(name)
        for seg in g["segments"].values():
            yield g, str(seg.attrs.get("case", case)), seg


@functools.cache
def code_digest() -> str:
    """SHA-256 of the source of vscreen's model, identification and pipeline layers.

    A development install (``pip install -e``) keeps one version string while its code
    is edited or pulled: with this in a store's fingerprint, ingest rewrites a store
    that an older build of the same version wrote, rather than keep its old results.
    """
    h = hashlib.sha256()
    for layer in ("model", "identification", "pipeline"):
        spec = importlib.util.find_spec(f"vscreen.{layer}")
        for folder in spec.submodule_search_locations if spec else ():
            for path in sorted(Path(folder).glob("*.py")):
                h.update(f"{layer}/{path.name}\0".encode())
                h.update(path.read_bytes())
    return h.hexdigest()


def vscreen_version() -> str:
    """Installed vscreen version, or 'unknown' when run from an uninstalled tree."""
    try:
        return version("vscreen")
    except PackageNotFoundError:  # pragma: no cover
        return "unknown"


def build_label(version: str, code: str = "") -> str:
    """A build as ``vscreen --version`` and the report name it: '0.1.0 (source
    a085fd8948db)', the first 12 digits of :func:`code_digest`; the version alone
    where no digest was stored (stores written before it was)."""
    return f"{version} (source {code[:12]})" if code else version


_STORAGE = dict(compression="gzip", compression_opts=4, shuffle=True, fletcher32=True)
"""How every non-empty dataset is stored: compressed and checksummed."""


def write_dataset(group: h5py.Group, name: str, data, unit: str, doc: str) -> h5py.Dataset:
    """Write one compressed, checksummed dataset with its unit and description."""
    data = np.ascontiguousarray(data)
    if data.dtype.kind == "f":
        data = data.astype(np.float64, copy=False)
    chunk = (min(max(data.shape[0], 1), 65536),) + data.shape[1:] if data.ndim else None
    storage = dict(chunks=chunk, **_STORAGE) if data.size else {}
    ds = group.create_dataset(name, data=data, **storage)
    ds.attrs["unit"] = unit
    ds.attrs["description"] = doc
    return ds


def append_dataset(group: h5py.Group, name: str, data, unit: str, doc: str) -> h5py.Dataset:
    """Append float64 samples to a resizable 1-D dataset, stored as :func:`write_dataset`
    stores one; created with its unit and description on the first call."""
    data = np.ascontiguousarray(data, dtype=np.float64)
    if name not in group:
        ds = group.create_dataset(
            name, shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(65536,), **_STORAGE
        )
        ds.attrs["unit"] = unit
        ds.attrs["description"] = doc
    ds = group[name]
    n = ds.shape[0]
    ds.resize((n + data.shape[0],))
    ds[n:] = data
    return ds


def content_digest(h5: h5py.File, groups=(), attrs=()) -> str:
    """SHA-256 of what ``groups`` hold (every dataset's values, dtype and shape, every
    attribute, by sorted name) and of the root's ``attrs``: equal for two stores whose
    ingested data for a stage is the same, however the files were compressed or chunked."""
    h = hashlib.sha256()

    def put_attrs(name, obj):
        for k in sorted(obj.attrs):
            h.update(f"{name}@{k}={np.asarray(obj.attrs[k]).tolist()!r};".encode())

    def put(name, obj):
        put_attrs(name, obj)
        if isinstance(obj, h5py.Dataset):
            data = obj[...]
            h.update(f"{name}:{data.dtype.str}{data.shape};".encode())
            h.update(np.ascontiguousarray(data).tobytes())

    for g in groups:
        if g not in h5:
            h.update(f"{g}:absent;".encode())
            continue
        put(g, h5[g])
        names: list[str] = []
        h5[g].visit(names.append)
        for name in sorted(names):
            put(f"{g}/{name}", h5[g][name])
    for k in attrs:
        h.update(f"@{k}={np.asarray(h5.attrs.get(k, '')).tolist()!r};".encode())
    return h.hexdigest()


def file_sha256(path: Path) -> str:
    """SHA-256 of a file's bytes, read in chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


INPUTS_CHANGED = "the campaign's files changed after this store was ingested"
"""How :func:`inputs_changed`'s warning begins: a stage's record keeps the warning of
the files' state when it ran, which a later ingest or a reverted edit outdates."""


def current_warnings(warnings, now: str) -> list[str]:
    """A stored record's ``warnings`` without the :data:`INPUTS_CHANGED` ones that
    :func:`inputs_changed` of the store no longer gives (``now``): a result kept by a
    re-ingest, or made before an edit was reverted, no longer asks for an ingest."""
    return [w for w in warnings if INPUTS_CHANGED not in w or (now and now in w)]


def inputs_changed(h5: h5py.File) -> str:
    """A warning when the files a campaign store was ingested from have changed since
    ('' when they have not, or the store does not say where they are, or they have
    moved): the stages then work on the data as ingested, not as the files now are."""
    root = Path(str(h5.attrs.get("campaign_dir", "")))
    if not h5.attrs.get("campaign_dir") or not root.is_dir():
        return ""
    old = json.loads(h5.attrs.get("inputs_json", "{}"))
    changed = []
    for name, digest in old.items():
        path = root / name
        if not path.is_file():
            changed.append(f"{name} removed")
        elif file_sha256(path) != digest:
            changed.append(f"{name} changed")
    if not changed:
        return ""
    return (
        f"{INPUTS_CHANGED} ({', '.join(changed)}, "
        f"in {root}): these results are of the data as ingested; run vscreen ingest "
        f"{root} --store {h5.filename} again to use the files as they are"
    )


def input_warnings(store: Path) -> list[str]:
    """:func:`inputs_changed` of a campaign store, as a stage's list of warnings."""
    with open_campaign(store) as h5:
        w = inputs_changed(h5)
    return [w] if w else []


def open_existing(
    path: Path, remedy: str = "ingest again to a new --store, or restore it from a copy"
) -> h5py.File | None:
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
        # HDF5 says "unable to lock file"; a truncated file's message has "sblock" in it
        if "unable to lock" in text or "already open" in text:
            raise StoreError(
                f"{path}: the store is open in another program (HDF5 file lock); "
                "close it and run again"
            ) from None
        what = "truncated (an interrupted copy?)" if "truncated" in text else "damaged"
        raise StoreError(f"{path}: the store is {what}, not readable HDF5; {remedy}") from None


def _lock_path(store: Path) -> Path:
    return store.with_name(f".{store.name}.lock")


@contextlib.contextmanager
def store_lock(store: str | Path):
    """Hold the store's writer lock for the block; then clean the stale temp files.

    The lock is an OS file lock (``filelock``) on ``.<store>.lock`` beside the
    store: the OS drops it when its process dies, so a killed run never
    leaves the store locked.

    Raises
    ------
    StoreError
        When another vscreen command holds the lock.
    """
    from filelock import FileLock, Timeout

    store = Path(store)
    store.parent.mkdir(parents=True, exist_ok=True)
    lock = FileLock(str(_lock_path(store)), timeout=0)
    try:
        lock.acquire()
    except Timeout:
        raise StoreError(
            f"{store}: another vscreen command is writing this store; wait for it to "
            "finish, then run again"
        ) from None
    try:
        # Holding the lock, no other writer of this store exists: any of its
        # temporary files are left over from a killed run.
        for tmp in glob.glob(str(store.parent / f".{glob.escape(store.name)}.*tmp")):
            with contextlib.suppress(OSError):
                Path(tmp).unlink()
        yield
    finally:
        lock.release()


class _SpaceGuard(io.RawIOBase):
    """The file HDF5 writes through (h5py's file-object driver), unbuffered.

    When the disk fills, the write does not fail back into HDF5 (which then
    crashes the interpreter in its clean-up): the file's content moves to
    memory, HDF5 finishes normally, and :attr:`failed` tells the caller to
    discard the file.
    """

    def __init__(self, path: Path, mode: str):
        super().__init__()
        self._file = open(path, mode, buffering=0)
        self._memory: io.BytesIO | None = None
        self.failed: OSError | None = None

    def _target(self):
        return self._file if self._memory is None else self._memory

    def _spill(self, exc: OSError) -> None:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise exc
        self.failed = exc
        pos = self._file.tell()
        self._file.seek(0)
        self._memory = io.BytesIO(self._file.read())
        self._memory.seek(pos)

    def readable(self):
        return True

    def writable(self):
        return True

    def seekable(self):
        return True

    def seek(self, offset, whence=0):
        return self._target().seek(offset, whence)

    def tell(self):
        return self._target().tell()

    def readinto(self, buffer):
        return self._target().readinto(buffer)

    def write(self, data):
        if self._memory is None:
            view, done = memoryview(data), 0
            try:
                while done < len(view):
                    done += self._file.write(view[done:])
                return done
            except OSError as exc:
                self._spill(exc)
        return self._memory.write(data)

    def truncate(self, size=None):
        if self._memory is None:
            try:
                return self._file.truncate(size)
            except OSError as exc:
                self._spill(exc)
        return self._memory.truncate(size)

    def flush(self):
        pass

    def close(self):
        self._file.close()
        super().close()


# HDF5 calls these back (the guard's methods): an interrupt raised there unwinds
# through HDF5's C code, which then crashes the interpreter (SIGSEGV) or loses it
defer_interrupts_in(
    f.__code__
    for name, f in vars(_SpaceGuard).items()
    if callable(f) and hasattr(f, "__code__") and name != "__init__"
)


def _disk_full(target: Path, written: int) -> StoreError:
    free = shutil.disk_usage(target.parent).free
    return StoreError(
        f"{target}: no space left on the disk of {target.parent} ({written / 1e6:.1f} MB "
        f"written, {free / 1e6:.1f} MB free); free some space or choose another --store"
    )


@contextlib.contextmanager
def write_store(target: Path, base: Path | None = None, track_order: bool | None = None):
    """Yield a new HDF5 file (a copy of ``base`` if given) that replaces ``target``
    atomically when the block ends without error.

    Raises
    ------
    StoreError
        When the disk fills (one line with the sizes); ``target`` is then untouched
        and the temporary file removed.
    """
    target = Path(target)
    try:
        with atomic_path(target) as tmp:
            if base is not None:
                shutil.copyfile(base, tmp)
            guard = _SpaceGuard(tmp, "r+b" if base is not None else "w+b")
            try:
                mode = "r+" if base is not None else "w"
                with (
                    interrupts_outside_callbacks(),
                    h5py.File(guard, mode, track_order=track_order) as h5,
                ):
                    yield h5
            finally:
                guard.close()
            if guard.failed:
                raise _disk_full(target, tmp.stat().st_size)
    except OSError as exc:  # the copy of base, or the fsync
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            raise _disk_full(target, 0) from None
        raise


def store_state(h5: h5py.File, groups=()) -> dict[str, str]:
    """What a stage read from a store: the ingest fingerprint and each ``group``'s record.

    :func:`rewrite_group` compares it with the store at write time, so results
    of data another command has since replaced are never written.
    """
    state = {"fingerprint": str(h5.attrs.get("fingerprint", ""))}
    for g in groups:
        text = str(h5[g].attrs.get("json", "")) if g in h5 else ""
        state[g] = hashlib.sha256(text.encode()).hexdigest()
    return state


def read_state(store: Path, groups=()) -> dict[str, str]:
    """:func:`store_state` of a campaign store, taken before a stage reads its inputs."""
    with open_campaign(store) as h5:
        return store_state(h5, groups)


@contextlib.contextmanager
def rewrite_group(store: Path, group: str, result, command: str, read: dict | None = None):
    """Yield a fresh ``group`` of a copy of the store, then replace the store with it.

    The group gets the result's JSON record (``result.to_json()``), its
    warnings, the vscreen version and the command line as attributes. Atomic
    and under the store's lock: an interrupted run leaves the store as it was;
    a re-run replaces the group.

    Parameters
    ----------
    read : :func:`store_state` of the store when the stage read its inputs;
        the write is refused if the store has changed since.
    """
    store = Path(store)
    with store_lock(store):
        with write_store(store, base=store) as h5:
            if read is not None:
                now = store_state(h5, [k for k in read if k != "fingerprint"])
                if now != read:
                    changed = ", ".join(k for k in read if now.get(k) != read[k])
                    raise StoreError(
                        f"{store}: another command changed the store while this one ran "
                        f"({changed}); its results would not match the data: run it again"
                    )
            if group in h5:
                del h5[group]
            g = h5.require_group(group)
            g.attrs.update(
                vscreen_version=vscreen_version(),
                vscreen_code=code_digest(),
                command=command,
                json=json.dumps(result.to_json()),
                warnings_json=json.dumps(list(result.warnings)),
            )
            yield g


@contextlib.contextmanager
def open_campaign(store: Path):
    """Open a campaign store for reading, or raise one clear :class:`StoreError`.

    A group, dataset or attribute missing inside the block (h5py's KeyError: a
    store written by another vscreen version, or edited) is a :class:`StoreError` too.
    """
    h5 = open_existing(Path(store))
    if h5 is None:
        raise StoreError(f"{store}: no such store; run vscreen ingest first")
    with h5:
        if h5.attrs.get("kind") != "campaign":
            raise StoreError(
                f"{store}: not a campaign store (kind = {quote(h5.attrs.get('kind'))})"
            )
        try:
            yield h5
        except KeyError as exc:
            detail = str(exc.args[0] if exc.args else exc)[:100]
            raise StoreError(
                f"{store}: the store lacks what this stage reads ({detail}); "
                "written by another vscreen version, or edited: ingest again"
            ) from None


def machine_of(h5: h5py.File):
    """The machine a campaign store describes (its manifest's ``[machine]`` over Table 1)
    and the keys the manifest gave; Table 1 and {} for a store without a description."""
    from vscreen.model.params import ModelParams
    from vscreen.pipeline.paramfile import params_from_dict

    given = json.loads(h5.attrs.get("machine_given_json", "{}"))
    return (params_from_dict(given) if given else ModelParams()), given


def store_machine(store: Path):
    """:func:`machine_of` a campaign store, by path."""
    with open_campaign(store) as h5:
        return machine_of(h5)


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
