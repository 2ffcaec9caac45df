"""JAX's persistent compilation cache for jaxbody's processes: the command line and batch workers.

A fit compiles its solves once per process (about 15 s on a 2-core CPU,
three times a fit's own time); a batch worker or a second ``jaxbody
fit-scan`` then reads them from disk instead. The cache lives beside the
models (``~/.cache/jaxbody/jax``, or under the JAXBODY_CACHE variable);
JAXBODY_COMPILATION_CACHE=0 turns it off. A library user keeps JAX's own
setting: only the entry points call :func:`enable`, and the batch workers of
a Ray jaxbody started (a Ray the caller started keeps the caller's).
"""

from __future__ import annotations

import os

__all__ = ["enable", "environment", "folder"]

MIN_COMPILE_SECONDS = 0.0  # every compilation: a one-body command is mostly small ones (0.1 to 0.3 s each)


def folder():
    """The cache's folder (a Path): ``jax`` in jaxbody's cache folder."""
    from jaxbody.model.file import cache_dir

    return cache_dir() / "jax"


def _wanted() -> bool:
    return os.environ.get("JAXBODY_COMPILATION_CACHE", "1") != "0"


def enable() -> None:
    """Point JAX's persistent compilation cache at jaxbody's cache folder (once per process)."""
    import jax

    if not _wanted() or jax.config.jax_compilation_cache_dir:
        return
    where = folder()
    try:
        where.mkdir(parents=True, exist_ok=True)
    except OSError:  # a read-only home: compile every time, as without the cache
        return
    jax.config.update("jax_compilation_cache_dir", str(where))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)


def environment() -> dict[str, str]:
    """Environment variables that give another process this cache as :func:`enable` gives it this one (JAX reads
    them at import): a notebook's kernel, or the workers of a Ray you start yourself,
    ``ray.init(runtime_env={"env_vars": environment()})``. Empty when JAXBODY_COMPILATION_CACHE=0."""
    if not _wanted():
        return {}
    return {"JAX_COMPILATION_CACHE_DIR": str(folder()),
            "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": str(MIN_COMPILE_SECONDS)}
