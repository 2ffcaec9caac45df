"""Writing files atomically: a file appears whole, or not at all.

Each write goes to a temporary file beside the target, named
``.<name>.<random>.jaxbody-tmp``, which is renamed over the target once
complete; on any failure the temporary file is removed. The result gets the
permissions a plain ``open(path, "w")`` would give (the process's umask), not
the private ones of a temporary file.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["atomic_write_bytes", "check_output_path", "TMP_SUFFIX"]

TMP_SUFFIX = ".jaxbody-tmp"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename. Returns the path."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"cannot write {path}: it is a folder; name a file inside it")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TMP_SUFFIX)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def check_output_path(path: str | None, suffixes: tuple[str, ...]) -> None:
    """Refuse an output path that cannot be written, before the work that would fill it."""
    if path is None:
        return
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise ValueError(f"-o must end in {', '.join(suffixes)}, got {path}")
    if p.is_dir():
        raise ValueError(f"-o {path} is a folder: name a file inside it")
    parent = p.parent if str(p.parent) else Path(".")
    for ancestor in (parent, *parent.parents):
        if ancestor.exists():
            if not ancestor.is_dir():
                raise ValueError(f"cannot write {path}: {ancestor} is a file, not a folder")
            if not os.access(ancestor, os.W_OK | os.X_OK):
                raise ValueError(f"cannot write {path}: no permission to write in {ancestor}")
            break
