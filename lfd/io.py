"""The one on-disk format of ``lfd``: versioned, pickle-free ``.npz`` archives.

Every file that ``lfd`` writes (demonstrations, TP-HSMM models, skills) is an archive made by
:func:`save_archive` and read back by :func:`load_archive`:

* a ``numpy.savez_compressed`` zip of plain numeric / boolean / string arrays, read with
  ``allow_pickle=False``, so loading a file can never execute code;
* one extra entry ``__meta__``: a JSON string (strict JSON: no NaN or infinity) holding the
  caller's metadata and four reserved keys

  ==================  ==============================================================
  ``format``          the kind of content, e.g. ``"lfd.tphsmm"``, ``"lfd.demo"``
  ``version``         integer version of that kind's layout (bumped on any change)
  ``lfd_version``     the ``lfd.__version__`` that wrote the file
  ``created``         UTC time of writing, ISO 8601
  ==================  ==============================================================

* written atomically: to a temporary file in the target directory, flushed to disk, then
  renamed over the target with ``os.replace``, so a crash or an error never leaves a
  half-written file behind (an existing file is either kept or fully replaced).

A reader states which kind and which versions it understands; anything else is refused with a
:class:`FormatError` (a ``ValueError``) that says why: a file of another kind, a version this
``lfd`` does not know (written by a newer ``lfd``?), a missing file
(:class:`ArchiveNotFoundError`, also a ``FileNotFoundError``), a corrupt or truncated file.
"""

from __future__ import annotations

import contextlib
import json
import os
import uuid
import zipfile
import zlib
from collections.abc import Iterable, Iterator, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

import numpy as np

from lfd import __version__

__all__ = [
    "FormatError",
    "ArchiveNotFoundError",
    "save_archive",
    "load_archive",
    "json_ready",
    "atomic_file",
    "write_atomic",
    "META_KEY",
    "RESERVED_META_KEYS",
]

#: Name of the archive entry that holds the JSON metadata.
META_KEY = "__meta__"
#: Metadata keys written by :func:`save_archive` itself; callers may not set them.
RESERVED_META_KEYS = ("format", "version", "lfd_version", "created")


class FormatError(ValueError):
    """A file is not a readable ``lfd`` archive of the expected kind and version."""


class ArchiveNotFoundError(FormatError, FileNotFoundError):
    """The archive does not exist (both a :class:`FormatError` and a ``FileNotFoundError``)."""


def _lfd_version() -> str:
    return __version__


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):  # numpy scalars (np.int64, np.float32, np.bool_)
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(
        f"metadata value of type {type(o).__name__} is not JSON-serialisable "
        "(store arrays in `arrays`, not in `meta`)"
    )


def json_ready(o: Any) -> Any:
    """A copy of ``o`` that ``json.dumps`` takes: dict keys as strings, tuples and arrays as
    lists, numpy scalars as Python numbers; other values unchanged."""
    if isinstance(o, dict):
        return {str(k): json_ready(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [json_ready(v) for v in o]
    if isinstance(o, np.ndarray):
        return json_ready(o.tolist())
    if isinstance(o, np.generic):
        return o.item()
    return o


def _check_array(name: str, value: Any) -> np.ndarray:
    if not isinstance(name, str) or not name:
        raise ValueError(f"save_archive: array names must be non-empty strings, got {name!r}")
    if name == META_KEY:
        raise ValueError(f"save_archive: the array name {META_KEY!r} is reserved for metadata")
    arr = np.asarray(value)
    if arr.dtype.hasobject or arr.dtype.kind not in "biufcUSmM":
        raise ValueError(
            f"save_archive: array {name!r} has dtype {arr.dtype}, which needs pickle; only "
            "numeric, boolean and string arrays can be stored"
        )
    return arr


def save_archive(
    path: str | os.PathLike,
    kind: str,
    version: int,
    arrays: Mapping[str, np.ndarray],
    meta: Mapping[str, Any] | None = None,
) -> Path:
    """Write ``arrays`` and ``meta`` as an ``lfd`` archive of ``kind`` and ``version`` at ``path``.

    ``path`` is used exactly as given (no suffix is added; ``.npz`` is the convention). The write
    is atomic: a temporary file next to the target is renamed over it only once complete.
    ``meta`` must be JSON-serialisable (numpy scalars are converted) and must not use the
    reserved keys ``format``, ``version``, ``lfd_version``, ``created``. Returns the path.
    """
    if not isinstance(kind, str) or not kind:
        raise ValueError(f"save_archive: kind must be a non-empty string, got {kind!r}")
    if isinstance(version, bool) or not isinstance(version, int | np.integer) or version < 1:
        raise ValueError(f"save_archive: version must be an integer >= 1, got {version!r}")
    meta = dict(meta or {})
    clash = [k for k in RESERVED_META_KEYS if k in meta]
    if clash:
        raise ValueError(f"save_archive: metadata keys {clash} are reserved (written by lfd.io)")
    full_meta = {
        "format": kind,
        "version": int(version),
        "lfd_version": _lfd_version(),
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        **meta,
    }
    try:
        meta_json = json.dumps(full_meta, default=_json_default, allow_nan=False, sort_keys=True)
    except (TypeError, ValueError) as e:
        raise ValueError(f"save_archive: metadata is not storable as strict JSON: {e}") from None
    payload = {name: _check_array(name, value) for name, value in arrays.items()}
    payload[META_KEY] = np.array(meta_json)

    path = Path(path)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"save_archive: directory {path.parent} does not exist")
    with atomic_file(path, binary=True) as f:
        np.savez_compressed(f, **payload)
    return path


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, binary: bool = False) -> Iterator[IO]:
    """A file opened for writing that replaces ``path`` only once it is complete and on disk:
    a temporary file next to it, flushed and synced, then renamed over it (an interruption
    leaves the old file or none, never half a file)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    # os.open honours the umask (tempfile.mkstemp would leave the final file mode 0600)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb" if binary else "w",
                       **({} if binary else {"encoding": "utf-8", "newline": ""})) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically (:func:`atomic_file`)."""
    with atomic_file(path) as f:
        f.write(text)


def load_archive(
    path: str | os.PathLike, kind: str, supported_versions: Iterable[int]
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read an ``lfd`` archive of ``kind`` written in one of ``supported_versions``.

    Returns ``(arrays, meta)``: all arrays loaded into memory, and the metadata dictionary
    (the caller's keys plus ``format``, ``version``, ``lfd_version``, ``created``).
    Raises :class:`ArchiveNotFoundError` for a missing file and :class:`FormatError` for a
    corrupt file, a file of another kind, or a version outside ``supported_versions``.
    """
    path = Path(path)
    supported = sorted(int(v) for v in supported_versions)
    if not supported:
        raise ValueError("load_archive: supported_versions is empty")
    if not path.exists():
        raise ArchiveNotFoundError(f"{path}: no such file (expected a {kind!r} archive)")
    if path.is_dir():
        raise FormatError(f"{path}: is a directory, not a {kind!r} archive")
    with open(path, "rb") as f:
        magic = f.read(6)
    if magic.startswith(b"\x93NUMPY"):
        raise FormatError(f"{path}: a single .npy array, not an lfd archive ({kind!r})")
    if not magic.startswith((b"PK\x03\x04", b"PK\x05\x06")):
        raise FormatError(f"{path}: not an lfd archive (not an .npz / zip file); expected {kind!r}")
    try:
        with np.load(path, allow_pickle=False) as npz:
            if META_KEY not in npz.files:
                raise FormatError(
                    f"{path}: not an lfd archive (no {META_KEY!r} entry); expected a {kind!r} file"
                )
            meta_json = npz[META_KEY]
            arrays = {name: npz[name] for name in npz.files if name != META_KEY}
    except FormatError:
        raise
    except (zipfile.BadZipFile, zlib.error, OSError, EOFError, ValueError, KeyError) as e:
        raise FormatError(
            f"{path}: not a readable lfd archive (corrupt or truncated file?): "
            f"{type(e).__name__}: {e}"
        ) from None
    try:
        meta = json.loads(str(meta_json[()]))
    except (json.JSONDecodeError, TypeError, ValueError, IndexError) as e:
        raise FormatError(f"{path}: corrupt metadata ({e})") from None
    if not isinstance(meta, dict) or "format" not in meta or "version" not in meta:
        raise FormatError(f"{path}: corrupt metadata (no 'format' / 'version' keys)")
    if meta["format"] != kind:
        raise FormatError(f"{path}: is a {meta['format']!r} archive, not a {kind!r} archive")
    version = meta["version"]
    if version not in supported:
        writer = meta.get("lfd_version", "?")
        hint = (
            "written by a newer lfd?"
            if isinstance(version, int) and version > supported[-1]
            else "a version this lfd no longer reads"
        )
        raise FormatError(
            f"{path}: {kind!r} archive of version {version!r} (written by lfd {writer}; {hint}); "
            f"this lfd ({_lfd_version()}) supports versions {supported}"
        )
    return arrays, meta
