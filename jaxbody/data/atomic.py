"""Writing files atomically: a file appears whole, or not at all.

Each write goes to a temporary file beside the target, named
``.<name>.<pid>.<random>.jaxbody-tmp``, which is renamed over the target once
complete; on any failure the temporary file is removed, and one left by a
process that was killed (its pid no longer running on this machine) is removed
by the next write of the same target. The result gets the permissions a plain
``open(path, "w")`` would give (the process's umask), not the private ones of
a temporary file. A target that is a symbolic link is written through: the
file it points to is replaced and the link stays. A link on the way that
cannot be followed (one that loops back to itself, or a folder link to
nothing) is refused with what is wrong with it, not a "Symlink loop" or
"File exists" from deep inside pathlib.
"""

from __future__ import annotations

import errno
import os
import re
import resource
import shutil
import tempfile
from pathlib import Path

__all__ = ["atomic_write_bytes", "check_output_path", "TMP_SUFFIX"]

TMP_SUFFIX = ".jaxbody-tmp"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def _remove_stale(path: Path) -> None:
    """Remove the temporary files of earlier writes of ``path`` whose process is gone."""
    pattern = re.compile(re.escape(f".{path.name}.") + r"(\d+)\.[^.]+" + re.escape(TMP_SUFFIX) + "$")
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return
    for entry in entries:
        m = pattern.match(entry.name)
        if m and int(m.group(1)) != os.getpid() and not _alive(int(m.group(1))):
            try:
                os.unlink(entry.path)
            except OSError:
                pass


def _broken_link(path: Path) -> tuple[int, str] | None:
    """(errno, why) for the first symbolic link on the way to ``path`` that cannot be followed, or None.

    Each leading part of the path that is a link is followed with ``os.stat``:
    ELOOP is a link that leads back to itself (``a -> b -> a``, or ``d -> d``);
    a link to nothing is broken when it stands for a folder on the way (the
    file at the end may point to a file not yet written: it is written through).
    """
    parts = path.parts
    for i in range(1, len(parts) + 1):
        prefix = Path(*parts[:i])
        if not prefix.is_symlink():  # lstat: an unreadable earlier part was reported at its own turn
            continue
        try:
            os.stat(prefix)
        except OSError as e:
            target = os.readlink(prefix)
            if e.errno == errno.ELOOP:
                return errno.ELOOP, (f"{prefix} is a symbolic link that loops (to {target}, which leads back to it): "
                                     "remove the link or point it at a real file or folder")
            if i < len(parts):
                return errno.ENOENT, (f"{prefix} is a symbolic link to {target}, which does not exist: create that "
                                      "folder or remove the link")
    return None


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename. Returns the path.

    Raises:
        OSError: the file cannot be written (the message names it and says why).
    """
    path = Path(path)
    broken = _broken_link(path)
    if broken is not None:
        raise OSError(broken[0], f"cannot write {path}: {broken[1]}")
    if path.is_symlink():
        path = path.resolve()
    if path.is_dir():
        raise IsADirectoryError(f"cannot write {path}: it is a folder; name a file inside it")
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _remove_stale(path)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=TMP_SUFFIX)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as e:
        raise OSError(e.errno, f"cannot write {path}: {e.strerror or e}") from None
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    return path


def check_output_path(path: str | None, suffixes: tuple[str, ...], *, size_hint: int = 0) -> None:
    """Refuse an output path that cannot be written, before the work that would fill it.

    size_hint: about how many bytes will be written; refused at once when the
    disk has less free space or the process's file-size limit is lower.

    Raises:
        ValueError: what is wrong with the path (a folder, a symbolic link that
            loops or leads to nothing, no permission, no space) and how to fix it.
    """
    if path is None:
        return
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise ValueError(f"-o must end in {', '.join(suffixes)}, got {path}")
    broken = _broken_link(p)
    if broken is not None:
        raise ValueError(f"cannot write {path}: {broken[1]}")
    if p.is_symlink():
        p = p.resolve()
    if p.is_dir():
        raise ValueError(f"-o {path} is a folder: name a file inside it")
    parent = p.parent if str(p.parent) else Path(".")
    for ancestor in (parent, *parent.parents):
        if ancestor.exists():
            if not ancestor.is_dir():
                raise ValueError(f"cannot write {path}: {ancestor} is a file, not a folder")
            if not os.access(ancestor, os.W_OK | os.X_OK):
                raise ValueError(f"cannot write {path}: no permission to write in {ancestor}")
            if size_hint and shutil.disk_usage(ancestor).free < size_hint:
                raise ValueError(f"cannot write {path}: {ancestor} has less than {size_hint / 2**20:.1f} MiB free")
            break
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if size_hint and limit != resource.RLIM_INFINITY and limit < size_hint:
        raise ValueError(f"cannot write {path}: this process may write files of at most {limit} bytes "
                         f"(ulimit -f), and it needs about {size_hint / 2**20:.1f} MiB")
