"""A method's 19 measurements as functions of its features: the model's measure basis, built once.

A method's body is linear in its features, ``vertices.ravel() = x @ linear +
offset`` (:class:`~jaxbody.model.maps.MethodMaps`), so with x~ = [x, 1]:

- every path point is linear in x~ (the definition's barycentric weights on
  the basis rows), and a path length is the polyline length of those points;
- the height is the spread of the vertices' heights, each linear in x~;
- the enclosed volume, a sum over the closed surface's triangles of
  a . (b x c) / 6 with every corner linear in x~, is a cubic form in x~,
  sum_ijk T_ijk x~_i x~_j x~_k, whose 20 x 20 x 20 coefficients are summed
  over the triangles once per model and method.

:func:`build_measure_basis` makes it when a model is trained (the model file
stores it); :func:`jaxbody.online.basis_measure.measure_features` evaluates it.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxbody.measurements.definition import MeasurementDefinition
from jaxbody.model.maps import MethodMaps

__all__ = ["MeasureBasis", "build_measure_basis", "measure_basis_of", "MEASURE_BASIS_FIELDS"]

MEASURE_BASIS_FIELDS = ("points", "heights", "volume")  # what a model file stores of it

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


def build_measure_basis(maps: MethodMaps, definition: MeasurementDefinition) -> MeasureBasis:
    """A method's :class:`MeasureBasis` from its maps and the measurement definition (numpy, about a second)."""
    d, mm = definition, maps
    n = d.n_vertices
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
        # a . (b x c) summed over the triangles, one coordinate term at a time as a matrix product (BLAS):
        # (b x c)_i = b_e c_g - b_g c_e for (i, e, g) a cyclic turn of (0, 1, 2).
        for i, e, g in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
            for sign, be, cg in ((1.0, e, g), (-1.0, g, e)):
                ab = (a[:, None, :, i] * b[None, :, :, be]).reshape(400, -1)  # (20 * 20, Fc)
                cubic += sign * (ab @ c[:, :, cg].T).reshape(20, 20, 20) / 6.0
    # Only the symmetric part acts on x~ x~ x~.
    sym = sum(np.transpose(cubic, p) for p in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0))) / 6
    return measure_basis_of(points, rows[:, :, 2], sym, d)


def measure_basis_of(points, heights, volume, definition: MeasurementDefinition) -> MeasureBasis:
    """A stored :class:`MeasureBasis` (its arrays, as a model file keeps them) with the definition's paths."""
    d = definition
    return MeasureBasis(points=jnp.asarray(points, jnp.float32), heights=jnp.asarray(heights, jnp.float32),
                        volume=jnp.asarray(volume, jnp.float32), point_next=d.point_next,
                        point_measurement=d.point_measurement, density=float(d.density), kinds=tuple(d.kinds))
