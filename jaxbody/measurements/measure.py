"""The 19 measurements of a body mesh, as pure JAX functions.

Because a :class:`~jaxbody.measurements.definition.MeasurementDefinition`
fixes its points on the topology, a measurement is a smooth function of the
vertex positions: :func:`measure` is jit-able, vmap-able over bodies and
differentiable in the vertices. Lengths come out in millimetres, weight in
kilograms; vertices go in in metres. :func:`measure_batch` is the one way to
measure many bodies (compiled once, in padded chunks).

Closed loops can also be measured as a tape measure would (``tape=True``): the
perimeter of the convex hull of the loop in its plane, computed with Cauchy's
formula (the perimeter of a convex set is the integral of its support function
over the directions), which keeps it differentiable and free of data-dependent
control flow.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from jaxbody.measurements.definition import MeasurementDefinition
from jaxbody.measurements.names import MEASUREMENT_NAMES, N_MEASUREMENTS

__all__ = ["measure", "measure_batch", "path_points", "path_lengths", "by_kind", "enclosed_volume", "as_dict",
           "check_vertices"]

_TAPE_DIRECTIONS = 512  # Cauchy-formula quadrature; error below 1e-4 relative.
BATCH = 128  # bodies per compiled chunk of measure_batch


def check_vertices(definition: MeasurementDefinition, vertices) -> None:
    """Refuse vertices that are not (V, 3) of the definition's topology."""
    shape = tuple(vertices.shape)
    if len(shape) != 2 or shape[1] != 3:
        raise ValueError(f"vertices must have shape (V, 3), got {shape}")
    if shape[0] != definition.n_vertices:
        raise ValueError(
            f"the mesh has {shape[0]} vertices but the {definition.topology!r} measurement "
            f"definition is for {definition.n_vertices}: measure it with the definition "
            "of its own topology"
        )


def path_points(definition: MeasurementDefinition, vertices: Float[Array, "V 3"]) -> Float[Array, "P 3"]:
    """The (P, 3) positions of all path points on a body (metres)."""
    return jnp.einsum("pk,pkd->pd", definition.point_weights, vertices[definition.point_vertices])


def _safe_norm(x):
    # Zero-length segments (a path's end links to itself) must not give NaN gradients.
    sq = jnp.sum(x * x, axis=-1)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def path_lengths(definition: MeasurementDefinition, points: Float[Array, "P 3"]) -> Float[Array, "19"]:
    """Each measurement's path length (metres) from its path points (:func:`path_points`); 0 for the others."""
    seg = _safe_norm(points[definition.point_next] - points)
    return jax.ops.segment_sum(seg, definition.point_measurement, num_segments=N_MEASUREMENTS)


def by_kind(definition: MeasurementDefinition, lengths, extent, weight) -> Array:
    """The 19 rows in MEASUREMENT_NAMES order from each kind's part: ``lengths[i]`` for a path, ``extent`` for
    the height, ``weight`` for the volume (values or their derivatives: any trailing shape the parts share)."""
    return jnp.stack([lengths[i] if kind in ("open", "closed") else extent if kind == "vertical_extent" else weight
                      for i, kind in enumerate(definition.kinds)])


def _tape_lengths(definition, points):
    # Support function h(theta) of each loop in its plane; perimeter = int h dtheta.
    theta = jnp.linspace(0.0, 2 * jnp.pi, _TAPE_DIRECTIONS, endpoint=False)
    basis = definition.plane_basis[definition.point_measurement]  # (P, 2, 3)
    uv = jnp.einsum("pkd,pd->pk", basis, points)  # (P, 2)
    proj = uv[:, :1] * jnp.cos(theta) + uv[:, 1:] * jnp.sin(theta)  # (P, T)
    support = jax.ops.segment_max(proj, definition.point_measurement, num_segments=N_MEASUREMENTS)
    support = jnp.where(jnp.isfinite(support), support, 0.0)
    return support.sum(axis=1) * (2 * jnp.pi / _TAPE_DIRECTIONS)


def enclosed_volume(faces: Int[Array, "F 3"], vertices: Float[Array, "V 3"]) -> Float[Array, ""]:
    """Volume (m^3) enclosed by a closed, outward-oriented triangle surface."""
    # Translating to the centroid first keeps float32 round-off small.
    v = vertices - jnp.mean(vertices, axis=0)
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    return jnp.abs(jnp.sum(jnp.einsum("fd,fd->f", a, jnp.cross(b, c)))) / 6.0


def measure(
    definition: MeasurementDefinition, vertices: Float[Array, "V 3"] | Float[np.ndarray, "V 3"], *, tape: bool = False
) -> Float[Array, "19"]:
    """The 19 measurements of one body, in MEASUREMENT_NAMES order.

    Args:
        definition: the topology's measurement definition.
        vertices: (V, 3) vertex positions in metres.
        tape: measure circumferences as a tape measure would (convex hull of
            the loop in its plane) instead of along the surface section.

    Returns:
        (19,) lengths in mm, weight in kg.
    """
    check_vertices(definition, vertices)
    if isinstance(vertices, np.ndarray) and vertices.dtype == np.float64:
        # Scanner coordinates (1e5 m out) lose millimetres in float32: centred on the host in float64 first
        # (every measurement is translation-invariant).
        vertices = vertices - vertices.mean(axis=0)
    vertices = jnp.asarray(vertices, dtype=jnp.float32)
    points = path_points(definition, vertices)
    lengths = path_lengths(definition, points)
    if tape:
        closed = jnp.array([k == "closed" for k in definition.kinds])
        lengths = jnp.where(closed, _tape_lengths(definition, points), lengths)
    z = vertices[:, 2]
    extent = jnp.max(z) - jnp.min(z)
    weight = enclosed_volume(definition.volume_faces, vertices) * definition.density
    return by_kind(definition, lengths * 1000.0, extent * 1000.0, weight)


def measure_batch(
    definition: MeasurementDefinition, vertices: Float[np.ndarray, "N V 3"], *, tape: bool = False
) -> Float[np.ndarray, "N 19"]:
    """Measure many bodies: (N, V, 3) metres -> (N, 19) float32 numpy (mm, kg).

    jit + vmap over chunks of BATCH bodies; the last chunk is padded to the
    chunk size (a power of two up to BATCH for small N), so any N uses one of
    a handful of compiled shapes.
    """
    vertices = np.asarray(vertices)
    if vertices.ndim != 3:
        raise ValueError(f"vertices must have shape (N, V, 3), got {vertices.shape}")
    check_vertices(definition, vertices[0] if len(vertices) else np.zeros((definition.n_vertices, 3)))
    out = np.empty((len(vertices), N_MEASUREMENTS), np.float32)
    chunk = min(BATCH, 1 << max(len(vertices) - 1, 0).bit_length())
    for i in range(0, len(vertices), chunk):
        block = vertices[i : i + chunk]
        n = len(block)
        if n < chunk:
            block = np.concatenate([block, np.repeat(block[-1:], chunk - n, axis=0)])
        out[i : i + n] = np.asarray(_measure_vmapped(definition, jnp.asarray(block, jnp.float32), tape))[:n]
    return out


@eqx.filter_jit
def _measure_vmapped(definition, vertices, tape):
    return jax.vmap(lambda v: measure(definition, v, tape=tape))(vertices)


def as_dict(values) -> dict[str, float]:
    """A (19,) array as a {name: value} dict in MEASUREMENT_NAMES order."""
    values = np.asarray(values)
    if values.shape != (N_MEASUREMENTS,):
        raise ValueError(f"expected 19 values, got shape {values.shape}")
    return {k: float(v) for k, v in zip(MEASUREMENT_NAMES, values)}


