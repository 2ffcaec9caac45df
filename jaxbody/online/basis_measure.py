"""The 19 measurements of a collapsed body straight from its features, without building the mesh.

A method's body is linear in its features, ``vertices.ravel() = x @ linear +
offset`` (:mod:`jaxbody.online.maps`), so with x~ = [x, 1]:

- every path point is linear in x~ (the definition's barycentric weights on
  the basis rows), and a path length is the polyline length of those points;
- the height is the spread of the vertices' heights, each linear in x~;
- the enclosed volume, a sum over the closed surface's triangles of
  a . (b x c) / 6 with every corner linear in x~, is a cubic form in x~,
  sum_ijk T_ijk x~_i x~_j x~_k, whose 20 x 20 x 20 coefficients are summed
  over the triangles once per model and method.

So a batch's measurements cost a few small products per body instead of
gathering and summing the whole mesh: what lets ``model.reshape`` return the
measured values of 10 000 bodies at the speed of the core. The floor
placement is a translation, which none of the 19 sees.
"""

from __future__ import annotations

import weakref

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxbody.measurements.names import N_MEASUREMENTS

__all__ = ["MeasureBasis", "measure_basis", "measure_features"]

_FACE_CHUNK = 2048  # triangles per block while summing the volume's cubic form (bounds the temporary)


class MeasureBasis(eqx.Module):
    """A method's measurements as functions of x~ = [x, 1] (19 features and the constant).

    points: (20, P, 3) metres, each path point's coefficients; heights: (20, V) metres, each vertex's
    height's; volume: (20, 20, 20) m^3, the cubic form's coefficients (symmetrized); density kg/m^3.
    """

    points: Float[Array, "20 P 3"]
    heights: Float[Array, "20 V"]
    volume: Float[Array, "20 20 20"]
    point_next: Array
    point_measurement: Array
    density: float = eqx.field(static=True)
    kinds: tuple = eqx.field(static=True)


def _build(model, method) -> MeasureBasis:
    d = model.definition
    mm = model.methods[method]
    n = model.n_vertices
    rows = np.concatenate([np.asarray(mm.linear, np.float64), np.asarray(mm.offset, np.float64)[None]])
    rows = rows.reshape(20, n, 3)  # x~ coefficients of every vertex
    w, idx = np.asarray(d.point_weights, np.float64), np.asarray(d.point_vertices)
    points = np.einsum("pk,ipkd->ipd", w, rows[:, idx])
    # Centred on the constant body's centroid first, like enclosed_volume, so float32 inputs lose little.
    rows_c = rows.copy()
    rows_c[-1] -= rows[-1].mean(0)
    faces = np.asarray(d.volume_faces)
    cubic = np.zeros((20, 20, 20))
    for s in range(0, len(faces), _FACE_CHUNK):
        f = faces[s:s + _FACE_CHUNK]
        a, b, c = rows_c[:, f[:, 0]], rows_c[:, f[:, 1]], rows_c[:, f[:, 2]]  # (20, Fc, 3)
        cross = np.cross(b[:, None], c[None])  # (20, 20, Fc, 3)
        cubic += np.einsum("ifd,jkfd->ijk", a, cross) / 6.0
    # Only the symmetric part acts on x~ x~ x~.
    sym = sum(np.transpose(cubic, p) for p in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0))) / 6
    return MeasureBasis(points=jnp.asarray(points, jnp.float32), heights=jnp.asarray(rows[:, :, 2], jnp.float32),
                        volume=jnp.asarray(sym, jnp.float32), point_next=d.point_next,
                        point_measurement=d.point_measurement, density=float(d.density), kinds=tuple(d.kinds))


_CACHE: dict = {}


def measure_basis(model, method: str) -> MeasureBasis:
    """The model's :class:`MeasureBasis` for a method, built once per model object (about a second)."""
    key = (id(model), method)
    hit = _CACHE.get(key)
    if hit is None or hit[0]() is not model:
        if len(_CACHE) > 16:
            _CACHE.clear()
        hit = (weakref.ref(model), _build(model, method))
        _CACHE[key] = hit
    return hit[1]


@jax.jit
def measure_features(basis: MeasureBasis, x: Float[Array, "B 19"]) -> Float[Array, "B 19"]:
    """(B, 19) measurements (mm, kg) of the bodies of standardized features x (B, 19)."""
    xt = jnp.concatenate([x, jnp.ones(x.shape[:-1] + (1,), x.dtype)], axis=-1)
    points = jnp.einsum("bi,ipd->bpd", xt, basis.points)
    seg = jnp.linalg.norm(points[:, basis.point_next] - points, axis=-1)  # (B, P)
    owner = jax.nn.one_hot(basis.point_measurement, N_MEASUREMENTS, dtype=seg.dtype)
    lengths = seg @ owner  # (B, 19) metres, summed per path by a product rather than a scatter
    z = xt @ basis.heights
    extent = z.max(-1) - z.min(-1)
    volume = jnp.abs(jnp.einsum("ijk,bi,bj,bk->b", basis.volume, xt, xt, xt))
    out = []
    for i, kind in enumerate(basis.kinds):
        out.append({"open": lengths[:, i] * 1000.0, "closed": lengths[:, i] * 1000.0,
                    "vertical_extent": extent * 1000.0, "volume": volume * basis.density}[kind])
    return jnp.stack(out, axis=-1)
