"""jit across processes: a function's traced program kept on disk, beside JAX's compiled ones.

JAX's persistent compilation cache spares a new process XLA's compilation, not
the tracing and lowering before it: for a one-body command that is most of
its own work (about 0.3 s each for exact mode's solve and the Imputer's
chained equations, on a 2-core CPU). A function decorated with
:func:`persistent_jit` is, the first time any process calls it with
arguments of a new kind, exported (``jax.export``) and its program stored in
``exported/`` under JAX's cache folder; a later process calls the stored
program, whose compilation JAX's cache then answers.

Only where JAX's persistent cache is on (jaxbody's entry points turn it on:
:func:`jaxbody.compilation_cache.enable`); anywhere else the function is
equinox's ``filter_jit``, unchanged. The two run the same program: a stored
one is keyed by all it depends on (the function's name; its arguments'
structure, shapes, dtypes and static values; the text of jaxbody's source
files; the JAX, jaxlib and equinox versions; the 64-bit flag; the backend), so an edit or
an upgrade traces anew. A stored program that cannot be read, or a folder
that cannot be written, costs only the time it would have saved.

The decorated function takes arrays and static Python values (equinox
Modules of arrays included) and must return a tuple of arrays: a stored
program keeps only plain containers. Called inside another transformation
(jit, vmap, grad) it is traced there, as filter_jit would be.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
from pathlib import Path
from typing import Callable

import equinox as eqx
import jax

from jaxbody.data.atomic import atomic_write_bytes

__all__ = ["persistent_jit", "FOLDER"]

FOLDER = "exported"  # under JAX's persistent cache folder


@functools.cache
def _sources() -> str:
    """sha256 of jaxbody's source files: a stored program is the code that traced it."""
    digest = hashlib.sha256()
    root = Path(__file__).resolve().parent
    for path in sorted(root.rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    versions = [importlib.metadata.version(p) for p in ("jax", "jaxlib", "equinox")]
    return digest.hexdigest() + ":" + ":".join(versions)


def _folder() -> Path | None:
    where = jax.config.jax_compilation_cache_dir
    return Path(where) / FOLDER if where else None


def _key(name: str, leaves: list, treedef) -> str:
    kinds = [(tuple(x.shape), str(x.dtype), bool(getattr(x, "weak_type", False))) if eqx.is_array(x) else repr(x)
             for x in leaves]
    text = repr((name, str(treedef), kinds, bool(jax.config.jax_enable_x64), jax.default_backend(), _sources()))
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def persistent_jit(fn: Callable) -> Callable:
    """``eqx.filter_jit(fn)``, whose traced program a new process reads from disk (module docstring)."""
    jitted = eqx.filter_jit(fn)
    name = f"{fn.__module__}.{fn.__qualname__}"
    programs: dict[str, Callable] = {}  # this process's: key -> the stored program, jitted

    @functools.wraps(fn)
    def call(*args):
        folder = _folder()
        if folder is None:
            return jitted(*args)
        leaves, treedef = jax.tree_util.tree_flatten(args)
        arrays = [x for x in leaves if eqx.is_array(x)]
        if any(isinstance(x, jax.core.Tracer) for x in arrays):  # inside another transformation: trace it here
            return jitted(*args)
        key = _key(name, leaves, treedef)
        if key not in programs:
            program = _program(fn, leaves, treedef, arrays, folder / f"{key}.bin")

            def run(*given):
                return program.call(*given)

            run.__name__, run.__qualname__ = fn.__name__, fn.__qualname__  # JAX's logs name what compiled
            programs[key] = jax.jit(run)
        return programs[key](*arrays)

    return call


def _program(fn, leaves, treedef, arrays, path: Path):
    """The stored program at ``path``, else ``fn`` exported for these arguments and stored there."""
    import flatbuffers  # noqa: F401  (jax.export's serializer needs it: one of jaxbody's dependencies)
    from jax import export

    try:
        return export.deserialize(bytearray(path.read_bytes()))
    except Exception:  # missing, truncated or from another build: traced again below
        pass
    is_array = [eqx.is_array(x) for x in leaves]

    def flat(*given):
        it = iter(given)
        out = fn(*jax.tree_util.tree_unflatten(treedef, [next(it) if a else x for x, a in zip(leaves, is_array)]))
        if not isinstance(out, tuple) or not all(eqx.is_array(x) for x in out):
            raise TypeError(f"{fn.__qualname__}: a persistent_jit function returns a tuple of arrays")
        return out

    program = export.export(jax.jit(flat))(*arrays)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, bytes(program.serialize()))
    except OSError:  # a read-only cache: this process still runs the program
        pass
    return program
