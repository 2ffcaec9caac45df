"""The one file format of jaxbody's own files: a ``.npz`` with a JSON header and a checksum.

Datasets, trained models and measurement definitions are each one ``.npz``
archive: named arrays, plus an entry ``header`` holding a JSON object with the
file's ``format`` (what kind of file it is), its ``format_version`` and a
``sha256`` over both the arrays and the rest of the header, so that an edited
header is caught as surely as a damaged array. Nothing is ever unpickled.

:func:`read_container` refuses a truncated or corrupt file, a file of another
kind or version, and one that fails its checksum, all with
:class:`jaxbody.errors.FileFormatError` and a message that names the file and
the remedy.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
import zlib
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from jaxbody.data.atomic import atomic_write_bytes
from jaxbody.errors import FileFormatError

__all__ = ["digest", "write_container", "read_container"]


def digest(arrays: Mapping[str, np.ndarray], header: Mapping[str, Any]) -> str:
    """SHA-256 of named arrays (name, dtype, shape, bytes) and a JSON-serializable header."""
    h = hashlib.sha256()
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k])
        h.update(k.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    h.update(json.dumps({k: v for k, v in header.items() if k != "sha256"}, sort_keys=True).encode())
    return h.hexdigest()


def write_container(path: str | Path, kind: str, version: int, header: Mapping[str, Any],
                    arrays: Mapping[str, np.ndarray], *, compress: bool = False) -> str:
    """Write arrays and a header to one ``.npz``, atomically. Returns the file's sha256."""
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"jaxbody files end in .npz, got {path.name}")
    if "header" in arrays:
        raise ValueError("'header' is reserved for the file's header; rename that array")
    arrays = {k: np.asarray(v) for k, v in arrays.items()}
    head = dict(header, format=kind, format_version=version)
    head["sha256"] = digest(arrays, head)
    buf = io.BytesIO()
    (np.savez_compressed if compress else np.savez)(buf, header=np.array(json.dumps(head)), **arrays)
    atomic_write_bytes(path, buf.getvalue())
    return head["sha256"]


def read_container(path: str | Path, kind: str, version: int, *, required: tuple[str, ...] = (),
                   remedy: str = "write it again") -> tuple[dict, dict[str, np.ndarray]]:
    """Read and verify a file written by :func:`write_container`. Returns (header, arrays).

    Args:
        kind: the ``format`` the file must have (e.g. "jaxbody.BodyModel").
        version: the format version this jaxbody reads.
        required: arrays the file must hold.
        remedy: what the user should do with a bad file (the end of the message).

    Raises:
        FileNotFoundError: nothing at path.
        FileFormatError: everything else that is wrong with the file.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"a {kind} file is named by a path (str or Path), got {type(path).__name__}")
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no file at {path}")
    if path.is_dir():
        raise FileFormatError(f"{path} is a folder, not a {kind} file")

    def refuse(what: str):
        return FileFormatError(f"{path} {what}: {remedy}")

    if not zipfile.is_zipfile(path):  # numpy would try it as a bare array or a pickle
        if path.read_bytes()[:6] == b"\x93NUMPY":
            raise refuse("is a bare array, not a jaxbody file")
        raise refuse("is truncated or corrupt (it is not a .npz archive)")
    try:
        loaded = np.load(path, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise refuse("is a bare array, not a jaxbody file")
        with loaded as z:
            if "header" not in z.files:
                raise refuse(f"is not a {kind} file (it has no jaxbody header)")
            header = json.loads(str(z["header"]))
            arrays = {k: z[k] for k in z.files if k != "header"}
    except FileFormatError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, KeyError, zlib.error, UnicodeDecodeError) as e:
        raise refuse(f"is truncated or corrupt ({type(e).__name__})") from e
    except ValueError as e:  # a pickled (object) array, a bad JSON header, a malformed array
        what = "it holds pickled objects, which jaxbody never loads" if "pickle" in str(e) else \
            str(e).splitlines()[0][:80]
        raise refuse(f"is not a readable {kind} file ({what})") from e
    if not isinstance(header, dict):
        raise refuse(f"has a header that is not a JSON object ({type(header).__name__})")
    if header.get("format") != kind:
        raise refuse(f"is not a {kind} file (its format is {header.get('format')!r})")
    if header.get("format_version") != version:
        raise refuse(f"has {kind} format version {header.get('format_version')!r}; this jaxbody reads "
                     f"version {version}")
    if digest(arrays, header) != header.get("sha256"):
        raise refuse("does not match its checksum (the file was modified or damaged)")
    missing = sorted(set(required) - set(arrays))
    if missing:
        raise refuse(f"is missing the arrays {missing}")
    return header, arrays
