"""What exact mode needs of a model and method: the body space's directions and their motions of the paths.

Exact mode (:mod:`jaxbody.online.exact`) moves a method's body within the
model's body space, ``v(x, z) = offset + [x + dx, z] @ directions`` (up to
the translation that puts it on the floor): the method's 19 feature
displacements and the K population residual modes. Its Jacobian
needs each direction's motion of every path segment, each vertex's face
corners (to gather the volume's gradient) and the volume faces' winding; they
depend on the model and method only, so they are built once, when a model is
trained or loaded (:func:`build_exact_space`), and are part of the model.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from jaxbody.measurements.definition import MeasurementDefinition
from jaxbody.model.maps import MethodMaps
from jaxbody.precision import device_array

__all__ = ["ExactSpace", "build_exact_space", "incident_corners", "path_blocks", "path_jacobian",
           "segment_tangents", "height_jacobian"]


def incident_corners(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """(V, D) for each vertex the flat indices (face * 3 + corner) of its face corners, padded with 3F.

    A gather over this table sums per-corner terms into per-vertex ones, several
    times faster on CPU than the scatter-add a gradient of the volume would do.
    """
    corner = np.asarray(faces, np.int64).ravel()
    count = np.bincount(corner, minlength=n_vertices)
    order = np.argsort(corner, kind="stable")
    rank = np.arange(len(corner)) - np.repeat(np.cumsum(count) - count, count)
    table = np.full((n_vertices, max(int(count.max()), 1)), len(corner), np.int32)
    table[corner[order], rank] = order
    return table


def path_blocks(point_measurement: Int[np.ndarray, " P"], n_points: int) -> Int[np.ndarray, "19 Kp"]:
    """(19, Kp) each measurement's path points, padded with ``n_points`` (a row of zeros appended to the points).

    A measurement's length moves with its own segments only; gathered into a block per measurement, the
    Jacobian's product over the path points is 19 small dense GEMMs instead of a product against a one-hot
    owner matrix, which touched every segment for every measurement (most of a step's time).
    """
    owner = np.asarray(point_measurement)
    counts = np.bincount(owner, minlength=19)
    index = np.full((19, max(int(counts.max()), 1)), n_points, np.int32)
    for m in range(19):
        members = np.nonzero(owner == m)[0]
        index[m, :len(members)] = members
    return index


def path_jacobian(index: Int[Array, "19 Kp"], blocks: Float[Array, "19 Kp3 U"],
                  tangent: Float[Array, "P 3"]) -> Float[Array, "19 U"]:
    """(19, U) d path lengths / d u (metres per unit) from the segments' unit tangents and ``blocks``, each
    direction's motion of each measurement's segments (:func:`build_exact_space`)."""
    padded = jnp.concatenate([tangent, jnp.zeros((1, 3), tangent.dtype)])[index]  # (19, Kp, 3)
    return jnp.einsum("mk,mku->mu", padded.reshape(19, -1), blocks)


def segment_tangents(definition: MeasurementDefinition, points: Float[Array, "P 3"]) -> Float[Array, "P 3"]:
    """Each path segment's unit tangent (zero for a path's end, linked to itself)."""
    seg = points[definition.point_next] - points
    length = jnp.linalg.norm(seg, axis=-1, keepdims=True)
    return jnp.where(length > 0, seg / jnp.where(length > 0, length, 1.0), 0.0)


def height_jacobian(z: Float[Array, " V"], heights: Float[Array, "U V"], softness: float) -> Float[Array, " U"]:
    """d (max z - min z) / d u for vertex heights moving by ``heights`` per unit (metres per unit).

    The top and bottom vertices change as the body moves (a flat crown, a flat sole): their motion is averaged
    over the vertices within about ``softness`` metres of each, so a step anticipates the switch."""
    top = jax.nn.softmax((z - jnp.max(z)) / softness)
    bottom = jax.nn.softmax((jnp.min(z) - z) / softness)
    return heights @ (top - bottom)


class ExactSpace(eqx.Module):
    """What exact mode needs of a model and method (:func:`build_exact_space`), shared by every call.

    offset: the method's body at x = 0 (its collapsed map is ``vertices.ravel() = x @ linear + offset``, and
    ``linear`` is the first 19 directions); directions: (U, V, 3) the body space's U = 19 + K directions, the
    method's 19 then the K residual modes; segment_index: (19, Kp)
    each measurement's path segments (:func:`path_blocks`); segment_directions: (19, 3 Kp, U) each direction's
    motion of those segments; fields, field_segments: the same for the L = 19 measurements' local fields,
    which exact mode adds where the body space falls short; incident: (V, D) each vertex's face corners
    (:func:`incident_corners`); winding: +1 or -1, the volume faces' orientation.
    """

    offset: Float[Array, " VC"]  # VC = 3 V, the coordinates of the vertices
    feature_mean: Float[Array, "19"]
    feature_std: Float[Array, "19"]
    directions: Float[Array, "U V 3"]
    segment_index: Int[Array, "19 Kp"]
    segment_directions: Float[Array, "19 Kp3 U"]
    fields: Float[Array, "L V 3"]  # each measurement's local field (jaxbody.training.local_fields), one unit each
    field_segments: Float[Array, "19 Kp3 L"]  # their motions of each measurement's segments
    incident: Int[Array, "V D"]
    winding: Float[Array, ""]
    definition: MeasurementDefinition


def build_exact_space(maps: MethodMaps, residual_modes: Float[Array, "K V 3"], template: Float[Array, "V 3"],
                      feature_mean: Float[Array, "19"], feature_std: Float[Array, "19"],
                      definition: MeasurementDefinition, incident: Int[Array, "V D"],
                      local_fields: Float[Array, "L V 3"]) -> ExactSpace:
    """A method's :class:`ExactSpace` (numpy on the host, tens of milliseconds; float32 device arrays out).

    ``incident``: :func:`incident_corners` of the definition's volume faces, shared by every method.
    """
    d = definition
    linear = np.asarray(maps.linear, np.float32).reshape(19, -1, 3)
    directions = np.concatenate([linear, np.asarray(residual_modes, np.float32)])  # (U, V, 3)
    pv, pw, nxt = np.asarray(d.point_vertices), np.asarray(d.point_weights, np.float32), np.asarray(d.point_next)
    index = path_blocks(np.asarray(d.point_measurement), len(pv))

    def blocks(dirs):  # (U, V, 3) -> (19, 3 Kp, U): each direction's motion of each measurement's segments
        moved = np.einsum("pk,upkd->upd", pw, dirs[:, pv])
        segments = np.concatenate([moved[:, nxt] - moved, np.zeros((len(dirs), 1, 3), np.float32)], 1)
        return np.ascontiguousarray(segments[:, index].reshape(len(dirs), 19, -1).transpose(1, 2, 0))

    fields = np.asarray(local_fields, np.float32)
    t, f = np.asarray(template, np.float64), np.asarray(d.volume_faces)
    # enclosed_volume takes the signed volume's absolute value: the orientation is the topology's, found once.
    winding = np.sign(np.sum(t[f[:, 0]] * np.cross(t[f[:, 1]], t[f[:, 2]])))
    return ExactSpace(maps.offset, feature_mean, feature_std,
                      device_array(directions), device_array(index), device_array(blocks(directions)),
                      device_array(fields), device_array(blocks(fields)), incident, device_array(winding, np.float32),
                      d)
