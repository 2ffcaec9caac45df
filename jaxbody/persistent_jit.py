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
an upgrade traces anew; the settings that change a trace (FLAGS) are in the
key too. A stored program that cannot be read, a folder that cannot be
written, or a program jax.export cannot take costs only the time it would
have saved. A function with a closure, static values with no stable text
(an object's address), a remote cache folder or ``jax.disable_jit`` get plain
filter_jit.

The decorated function takes arrays and static Python values (equinox
Modules of arrays included) and must return a tuple of arrays: a stored
program keeps only plain containers. Called inside another transformation
(jit, vmap, grad) it is traced there, as filter_jit would be.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import inspect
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


#: Settings that change what a function traces to: a stored program is keyed by them too.
FLAGS = ("jax_enable_x64", "jax_default_matmul_precision", "jax_default_prng_impl", "jax_threefry_partitionable",
         "jax_numpy_rank_promotion", "jax_numpy_dtype_promotion")


def _folder() -> Path | None:
    where = jax.config.jax_compilation_cache_dir
    if not where or "://" in str(where) or jax.config.jax_disable_jit:  # a remote cache: JAX's alone
        return None
    return Path(where) / FOLDER


def _key(name: str, own: str, leaves: list, treedef) -> str | None:
    """The stored program's name, or None where a static value has no stable text (an object's address)."""
    statics = [repr(x) for x in leaves if not eqx.is_array(x)]
    if any(" at 0x" in r for r in statics) or " at 0x" in str(treedef):
        return None
    kinds = [(tuple(x.shape), str(x.dtype), bool(getattr(x, "weak_type", False))) for x in leaves
             if eqx.is_array(x)]
    flags = [str(getattr(jax.config, f, None)) for f in FLAGS]
    text = repr((name, own, str(treedef), kinds, statics, flags, jax.default_backend(), _sources()))
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _on_default_backend(arrays: list) -> bool:
    """Whether every array lives on the default backend (numpy arrays do: they are sent there)."""
    backend = jax.default_backend()
    for x in arrays:
        devices = getattr(x, "devices", None)
        if isinstance(x, jax.Array) and callable(devices) and any(d.platform != backend for d in devices()):
            return False
    return True


def persistent_jit(fn: Callable) -> Callable:
    """``eqx.filter_jit(fn)``, whose traced program a new process reads from disk (module docstring)."""
    jitted = eqx.filter_jit(fn)
    if fn.__closure__:  # what it captured is in no key: traced in each process, as filter_jit
        return jitted
    name = f"{fn.__module__}.{fn.__qualname__}"
    try:  # the function's own file, wherever it lives (jaxbody's files are in _sources)
        own = hashlib.sha256(Path(inspect.getsourcefile(fn)).read_bytes()).hexdigest()
    except (OSError, TypeError):
        return jitted
    programs: dict[str, Callable] = {}  # this process's: key -> the stored program (or filter_jit), jitted

    @functools.wraps(fn)
    def call(*args):
        folder = _folder()
        if folder is None:
            return jitted(*args)
        leaves, treedef = jax.tree_util.tree_flatten(args)
        arrays = [x for x in leaves if eqx.is_array(x)]
        if any(isinstance(x, jax.core.Tracer) for x in arrays):  # inside another transformation: trace it here
            return jitted(*args)
        if not _on_default_backend(arrays):  # a stored program runs on the default backend only
            return jitted(*args)
        try:
            key = _key(name, own, leaves, treedef)
        except Exception:  # noqa: BLE001 - no install metadata, an unreadable source: only the time is lost
            key = None
        if key is None:
            return jitted(*args)
        if key not in programs:
            try:
                programs[key] = _runner(fn, _program(fn, leaves, treedef, arrays, folder / f"{key}.bin"))
            except TypeError:  # the function's own mistake (its outputs): said, not hidden
                raise
            except Exception:  # noqa: BLE001 - a program jax.export cannot take: filter_jit, in this process
                programs[key] = None
        if programs[key] is None:
            return jitted(*args)
        return programs[key](*arrays)

    return call


def _runner(fn, program):
    """The stored program, jitted under the function's name (JAX's logs name what compiled)."""

    def run(*given):
        return program.call(*given)

    run.__name__, run.__qualname__ = fn.__name__, fn.__qualname__
    return jax.jit(run)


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
