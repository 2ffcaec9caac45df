"""The 19 measurements as functions of a body's coordinates in exact mode's body space.

Exact mode's bodies are ``v(w) = sum_i w_i D_i`` (D_0 the method's offset,
w_0 = 1, then the 19 feature directions and the K residual modes; see
:mod:`jaxbody.model.exact_space`). Measuring them as meshes costs a gather
over every volume face for each body and each step, most of a batch's time.
Lifted to the coordinates, every part is a small dense product instead:

- the path points are linear in w (a GEMM against each direction's points);
- the height is the extent (max - min) of the vertices' z, which are linear
  in w, taken over the candidate extremes: the vertices within EXTREME_BAND of
  the offset body's top or bottom (a sixth of them; a body's crown and soles
  stay among them), and exact mode takes its answer's height from the built
  mesh (:func:`jaxbody.online.exact.exact_vertices`), so a body whose top left
  them is judged by its true height;
- the enclosed volume is a homogeneous cubic in w, ``vol = S(w, w, w)``,
  S the symmetric (N, N, N) tensor of the directions' face terms
  (N = 20 + K); its gradient is ``3 S(., w, w)``.

The identities are exact for a closed surface (:func:`lift` checks that the
volume faces close); in float32 the lifted values agree with
:func:`jaxbody.measurements.measure.measure` of the built mesh to within
0.01 mm and 0.002 kg (tested; about 1e-3 mm seen). Building S costs about
N^2 (N + 1) / 2 F multiply-adds (0.3 s for K = 64 on two cores), so exact
mode lifts a space only for batches that pay for it, once a machine for
each model and method (:func:`kept_lift` stores it; later calls read it; ``jaxbody train`` stores the default
method's with the default models). The products run at
full float32 precision (``HIGHEST``): the offset's absolute coordinates pass
through them, which an accelerator's reduced-precision matmul would blur by
millimetres.
"""

from __future__ import annotations

import functools
import hashlib
import io
import os
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from jaxbody.measurements.measure import by_kind, path_lengths
from jaxbody.model.exact_space import ExactSpace, height_jacobian, path_jacobian, segment_tangents
from jaxbody.precision import device_array

__all__ = ["SpaceMeasure", "lift", "extremes", "kept_lift", "lift_path", "check_lift", "lifted_values",
           "lifted_jacobian", "lifted_values_and_jacobian", "EXTREME_BAND"]

_FACE_BLOCK = 2048  # faces per step of the tensor's product (memory: N^2 / 2 pairs of them at a time, 29 MB)
_EXACT = jax.lax.Precision.HIGHEST
_FORMAT = b"jaxbody lift 2"  # in the stored lift's key: a change of what lift computes must change it
_STORED = 16  # lifts kept on disk, the most recently used (the default models have 10 spaces; retraining adds)
EXTREME_BAND = 0.08  # metres: the height's candidate vertices lie this near the offset body's top or bottom


class SpaceMeasure(eqx.Module):
    """A body space's measurements as functions of its coordinates w (:func:`lift`).

    points: (N, P, 3) each direction's path points (metres per unit);
    heights: (N, C) each direction's heights of the C candidate extremes; extremes: (C,) those vertices
    (:func:`extremes`); volume: (N, N, N) the
    symmetric cubic of the signed enclosed volume (m^3; its sign is the faces' winding), directions centred on their
    vertex mean as :func:`~jaxbody.measurements.measure.enclosed_volume`
    centres a body.
    """

    points: Float[Array, "N P 3"]
    heights: Float[Array, "N C"]
    volume: Float[Array, "N N N"]
    extremes: Int[Array, " C"]


def _cubic(dirs, faces):
    # vol = sum_f zbar_f * (projected xy area)_f (the divergence theorem along z): zbar is linear in w and the
    # signed area quadratic, so the tensor is sum_f Z_if A_jkf, A the area's symmetric quadratic form; only its
    # pairs j <= k are summed (half the product), in face blocks, then made symmetric in all three indices.
    n = dirs.shape[0]
    centred = dirs - dirs.mean(1, keepdims=True)  # as enclosed_volume centres a body
    # A face's corners gathered as whole rows of a (V, 3, N) layout: gathering along the vertex axis of (N, V, 3)
    # copies three floats at a time, a third of the build's time.
    rows = centred.transpose(1, 2, 0)
    a, b, c = rows[faces[:, 0]], rows[faces[:, 1]], rows[faces[:, 2]]  # (F, 3, N)
    parts = tuple(p.T for p in ((a[:, 2] + b[:, 2] + c[:, 2]) / 3.0, b[:, 0] - a[:, 0], c[:, 1] - a[:, 1],
                                c[:, 0] - a[:, 0], b[:, 1] - a[:, 1]))  # each (N, F)
    j, k = np.triu_indices(n)

    def block(parts):
        z, e, g, h, q = parts  # area = (e g - h q) / 2 of the face's xy projection
        area = 0.25 * (e[j] * g[k] + e[k] * g[j] - h[j] * q[k] - h[k] * q[j])  # (pairs, faces)
        return jnp.dot(z, area.T, precision=_EXACT)

    pad = (-parts[0].shape[1]) % _FACE_BLOCK
    blocks = tuple(jnp.pad(p, ((0, 0), (0, pad))).reshape(n, -1, _FACE_BLOCK).transpose(1, 0, 2) for p in parts)
    paired = jax.lax.map(block, blocks).sum(0)  # (N, pairs)
    pair_of = np.zeros((n, n), np.int32)
    pair_of[j, k] = pair_of[k, j] = np.arange(len(j))
    t = paired[:, pair_of]  # (N, N, N), symmetric in its last two indices
    return (t + t.transpose(1, 0, 2) + t.transpose(2, 1, 0)) / 3.0


def lift(space: ExactSpace) -> SpaceMeasure:
    """The :class:`SpaceMeasure` of ``space`` (one compiled product, about 0.3 s for K = 64 on two cores).

    A pure function of the space: build it once and pass it to every exact-mode call that shares the space
    (:func:`jaxbody.online.exact.exact_vertices`'s ``lifted``)."""
    d = space.definition
    faces = np.ascontiguousarray(np.asarray(d.volume_faces))
    if not _closes(faces.tobytes(), faces.dtype.str, d.n_vertices):
        raise ValueError("the definition's volume faces do not close into one consistently wound surface: the "
                         "lifted volume would not be the mesh's")
    ends = extremes(space)
    return SpaceMeasure(*_lift_arrays(space.offset, space.directions, d.point_weights, d.point_vertices,
                                      d.volume_faces, ends), device_array(ends))


def extremes(space: ExactSpace) -> np.ndarray:
    """(C,) the vertices whose heights the lift keeps: within EXTREME_BAND of the offset body's top or bottom."""
    z = np.asarray(space.offset).reshape(-1, 3)[:, 2]
    return np.nonzero((z >= z.max() - EXTREME_BAND) | (z <= z.min() + EXTREME_BAND))[0].astype(np.int32)


@functools.lru_cache(maxsize=8)
def _closes(faces: bytes, dtype: str, n_vertices: int) -> bool:
    """Whether the faces (index triples as bytes, of ``dtype``) close into one consistently wound surface: every
    directed edge once, and its reverse too. Kept per faces: a model's every lift asks of the same ones."""
    faces = np.frombuffer(faces, dtype).reshape(-1, 3)
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = lambda e: np.unique(e[:, 0].astype(np.int64) * n_vertices + e[:, 1])  # noqa: E731
    forward, backward = key(directed), key(directed[:, ::-1])
    return len(forward) == len(directed) and np.array_equal(forward, backward)


@jax.jit
def _lift_arrays(offset, directions, point_weights, point_vertices, faces, ends):
    n_v = directions.shape[1]
    dirs = jnp.concatenate([jnp.reshape(offset, (1, n_v, 3)), directions])  # (N, V, 3)
    points = jnp.einsum("pk,npkd->npd", point_weights, dirs[:, point_vertices], precision=_EXACT)
    return points, dirs[:, ends, 2], _cubic(dirs, faces)


def kept_lift(space: ExactSpace) -> SpaceMeasure:
    """:func:`lift` of ``space``, kept in the cache: read when stored, else built (0.3 s) and stored.

    The stored lift (``lifts/`` under :func:`jaxbody.model.file.cache_dir`, about 7 MB for each model and
    method, the _STORED most recently used kept) is keyed by the digest of every array the lift is built from
    (content, not the object: nothing is kept per model behind its back), so a model's large exact-mode calls
    read it (about 30 ms with the digest) and a changed model never reads another's. A file that cannot be
    read as that lift is built again and written over; a cache that cannot be written costs the build each
    call."""
    path = lift_path(space)
    lifted = None if path is None else _read_stored(path, space)
    if lifted is None:
        lifted = lift(space)
        if path is not None:
            _store(path, lifted)
    return lifted


def lift_path(space: ExactSpace) -> Path | None:
    """Where :func:`kept_lift` stores the space's lift; None where there is no cache folder to name (no home)."""
    from jaxbody.model.file import cache_dir

    try:
        folder = cache_dir()
    except RuntimeError:  # Path.home() without a home
        return None
    if not folder.is_absolute():
        return None
    d = space.definition
    digest = hashlib.sha256(_FORMAT)
    for a in (space.offset, space.directions, d.point_weights, d.point_vertices, d.volume_faces):
        a = np.ascontiguousarray(np.asarray(a))
        digest.update(f"{a.dtype.str}{a.shape}".encode())
        digest.update(a.tobytes())
    return folder / "lifts" / f"{digest.hexdigest()[:32]}.npz"


def _read_stored(path: Path, space: ExactSpace) -> SpaceMeasure | None:
    ends = extremes(space)  # the heights' columns: the file's must be these (another band's would pair wrongly)
    n, p = 1 + space.directions.shape[0], space.definition.point_weights.shape[0]
    shapes = {"points": (n, p, 3), "heights": (n, len(ends)), "volume": (n, n, n)}
    try:
        with np.load(path, allow_pickle=False) as z:  # the archive's CRCs catch a damaged member
            arrays = {k: z[k] for k in shapes}
            stored_ends = z["extremes"]
    except Exception:  # noqa: BLE001 - a cache: whatever cannot be read as the lift (missing, damaged, another
        return None  # format, a bare .npy) is built again
    if any(a.shape != shapes[k] or a.dtype != np.float32 or not np.isfinite(a).all() for k, a in arrays.items()):
        return None
    if not np.array_equal(stored_ends, ends):
        return None
    try:
        os.utime(path)  # recently used: the last to go
    except OSError:
        pass
    return SpaceMeasure(**{k: device_array(a) for k, a in arrays.items()}, extremes=device_array(ends))


def _store(path: Path, lifted: SpaceMeasure) -> None:
    from jaxbody.data.atomic import atomic_write_bytes

    buffer = io.BytesIO()
    np.savez(buffer, points=np.asarray(lifted.points), heights=np.asarray(lifted.heights),
             volume=np.asarray(lifted.volume), extremes=np.asarray(lifted.extremes))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, buffer.getvalue())
    except OSError:  # a read-only or full cache: this call uses the lift it built, the next builds it again
        return
    used = []
    for f in path.parent.glob("*.npz"):
        try:
            used.append((f.stat().st_mtime, f))
        except OSError:  # gone meanwhile (another process tidying), or a broken link
            continue
    for _, f in sorted(used, key=lambda u: u[0], reverse=True)[_STORED:]:
        if f != path:  # never the one just written, whatever the clock says
            try:
                f.unlink()
            except OSError:
                pass


def check_lift(lifted: SpaceMeasure, space: ExactSpace, method: str) -> None:
    """Refuse a :class:`SpaceMeasure` that is not :func:`lift` of ``space`` (another method's or model's)."""
    ends = np.asarray(lifted.extremes)
    if (lifted.heights.shape != (1 + space.directions.shape[0], len(ends)) or len(ends) == 0
            or ends.min() < 0 or ends.max() >= space.directions.shape[1] or len(np.unique(ends)) != len(ends)
            or not np.allclose(np.asarray(lifted.heights[1]), np.asarray(space.directions[0, ends, 2]), atol=1e-7)):
        raise ValueError(f"lifted is not the lift of this model's {method!r} space: pass "
                         f"jaxbody.model.space_measure.lift(model.exact_spaces[{method!r}])")


def _signed_volume_parts(lifted: SpaceMeasure, w):
    """The signed volume S(w, w, w) (m^3) and its gradient 3 S(., w, w) (S symmetric)."""
    sww = jnp.dot(jnp.tensordot(lifted.volume, w, axes=([2], [0]), precision=_EXACT), w, precision=_EXACT)
    return jnp.dot(sww, w), 3.0 * sww


def _points(lifted, w):
    return jnp.tensordot(w, lifted.points, axes=1, precision=_EXACT)


def _values(space, points, z, vol):
    d = space.definition
    return by_kind(d, path_lengths(d, points) * 1000.0, (jnp.max(z) - jnp.min(z)) * 1000.0, jnp.abs(vol) * d.density)


def _jacobian(lifted, space, points, z, grad, height_softness):
    d = space.definition
    d_len = path_jacobian(space.segment_index, space.segment_directions, segment_tangents(d, points))
    d_height = height_jacobian(z, lifted.heights[1:], height_softness)
    return by_kind(d, d_len * 1000.0, d_height * 1000.0, grad[1:] * (d.density * space.winding))


def lifted_values(lifted: SpaceMeasure, space: ExactSpace, w: Float[Array, " N"]) -> Float[Array, "19"]:
    """The 19 measurements (mm, kg) of the body ``sum_i w_i D_i``, as :func:`measure` would give them (the height
    over the lift's candidate extremes: the body's own wherever its crown and soles stay among them)."""
    vol, _ = _signed_volume_parts(lifted, w)
    return _values(space, _points(lifted, w), jnp.dot(w, lifted.heights, precision=_EXACT), vol)


def lifted_jacobian(lifted: SpaceMeasure, space: ExactSpace, w: Float[Array, " N"],
                    height_softness: float) -> Float[Array, "19 U"]:
    """(19, U) d measurements / d w[1:] (mm and kg per unit), as exact mode's mesh Jacobian builds it."""
    _, grad = _signed_volume_parts(lifted, w)
    return _jacobian(lifted, space, _points(lifted, w), jnp.dot(w, lifted.heights, precision=_EXACT), grad,
                     height_softness)


def lifted_values_and_jacobian(lifted: SpaceMeasure, space: ExactSpace, w: Float[Array, " N"],
                               height_softness: float) -> tuple[Float[Array, "19"], Float[Array, "19 U"]]:
    """:func:`lifted_values` and :func:`lifted_jacobian` at once, the products they share taken once."""
    points, z = _points(lifted, w), jnp.dot(w, lifted.heights, precision=_EXACT)
    vol, grad = _signed_volume_parts(lifted, w)
    return _values(space, points, z, vol), _jacobian(lifted, space, points, z, grad, height_softness)
