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

:func:`build_measure_basis` makes it when a model is trained or loaded (the
model file stores the volume's form, the rest is a gather of the maps);
:func:`jaxbody.online.basis_measure.measure_features` evaluates it.
"""

from __future__ import annotations

import equinox as eqx
import numpy as np
from jaxtyping import Array, Float

from jaxbody.measurements.definition import MeasurementDefinition
from jaxbody.model.maps import MethodMaps
from jaxbody.precision import device_array

__all__ = ["MeasureBasis", "build_measure_basis", "volume_form"]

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


def _vertex_rows(maps: MethodMaps, n: int) -> np.ndarray:
    """(20, V, 3) float64: every vertex's coefficients of x~ = [x, 1]."""
    return np.concatenate([np.asarray(maps.linear, np.float64),
                           np.asarray(maps.offset, np.float64)[None]]).reshape(20, n, 3)


def volume_form(maps: MethodMaps, definition: MeasurementDefinition) -> np.ndarray:
    """(20, 20, 20) float64 m^3: the enclosed volume as a symmetric cubic form in x~ (what a model file stores;
    about 0.3 s)."""
    rows = _vertex_rows(maps, definition.n_vertices)
    # Centred on the constant body's centroid first, like enclosed_volume, so float32 inputs lose little.
    rows[-1] -= rows[-1].mean(0)
    faces = np.asarray(definition.volume_faces)
    cubic = np.zeros((20, 20, 20))
    for s in range(0, len(faces), _FACE_CHUNK):
        f = faces[s:s + _FACE_CHUNK]
        a, b, c = rows[:, f[:, 0]], rows[:, f[:, 1]], rows[:, f[:, 2]]  # (20, Fc, 3)
        # a . (b x c) summed over the triangles, one coordinate term at a time as a matrix product (BLAS):
        # (b x c)_i = b_e c_g - b_g c_e for (i, e, g) a cyclic turn of (0, 1, 2).
        for i, e, g in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
            for sign, be, cg in ((1.0, e, g), (-1.0, g, e)):
                ab = (a[:, None, :, i] * b[None, :, :, be]).reshape(400, -1)  # (20 * 20, Fc)
                cubic += sign * (ab @ c[:, :, cg].T).reshape(20, 20, 20) / 6.0
    # Only the symmetric part acts on x~ x~ x~.
    return sum(np.transpose(cubic, p) for p in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0))) / 6


def build_measure_basis(maps: MethodMaps, definition: MeasurementDefinition,
                        volume: np.ndarray | None = None) -> MeasureBasis:
    """A method's :class:`MeasureBasis` from its maps and the definition; ``volume`` the stored
    :func:`volume_form` (computed when not given). The path points and heights are a gather of the maps' rows
    (milliseconds), so only the volume's form is worth storing."""
    d = definition
    rows = _vertex_rows(maps, d.n_vertices)
    w, idx = np.asarray(d.point_weights, np.float64), np.asarray(d.point_vertices)
    points = np.einsum("pk,ipkd->ipd", w, rows[:, idx])
    volume = volume_form(maps, d) if volume is None else volume
    return MeasureBasis(points=device_array(points, np.float32), heights=device_array(rows[:, :, 2], np.float32),
                        volume=device_array(volume, np.float32), point_next=d.point_next,
                        point_measurement=d.point_measurement, density=float(d.density), kinds=tuple(d.kinds))
