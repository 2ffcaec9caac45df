"""Does a body mesh pass through itself? The generalized winding number test.

A closed surface that does not intersect itself has winding number 0 at
every point just outside it. Where one part of a body sinks into another (a
thigh into the other thigh, an arm into the torso), the vertices of the sunk
part lie inside the other: a point a little outside such a vertex, along its
normal, has winding number 1. The winding number of a closed triangle mesh at
a point is the sum of the triangles' signed solid angles over 4 pi (Van
Oosterom and Strackee's formula), a pure function of the vertices here,
jit-compiled and evaluated in chunks of points.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Float, Int

from jaxbody.data.mesh_graph import vertex_normals

__all__ = ["winding_numbers", "sunk_vertices"]

CHUNK = 64  # points per compiled evaluation, each against all faces at once


@jax.jit
def _winding(points, triangles):
    def one(p):
        a, b, c = (triangles[:, k] - p for k in range(3))
        la, lb, lc = (jnp.linalg.norm(x, axis=1) for x in (a, b, c))
        det = jnp.einsum("fi,fi->f", a, jnp.cross(b, c))
        den = la * lb * lc + jnp.einsum("fi,fi->f", a, b) * lc + jnp.einsum("fi,fi->f", b, c) * la \
            + jnp.einsum("fi,fi->f", c, a) * lb
        return jnp.sum(2.0 * jnp.arctan2(det, den)) / (4.0 * jnp.pi)

    return jax.vmap(one)(points)


def winding_numbers(points: Float[np.ndarray, "P 3"], vertices: Float[np.ndarray, "V 3"],
                    faces: Int[np.ndarray, "F 3"]) -> np.ndarray:
    """(P,) winding number of a closed, outward-facing triangle surface at each point (1 inside, 0 outside)."""
    points = np.asarray(points, np.float32)
    triangles = jnp.asarray(np.asarray(vertices, np.float32)[np.asarray(faces)])
    pad = (-len(points)) % CHUNK
    padded = np.concatenate([points, np.zeros((pad, 3), np.float32)]) if pad else points
    out = [np.asarray(_winding(jnp.asarray(padded[i : i + CHUNK]), triangles)) for i in range(0, len(padded), CHUNK)]
    return np.concatenate(out)[: len(points)]


def sunk_vertices(vertices: Float[np.ndarray, "V 3"], faces: Int[np.ndarray, "F 3"], *, offset: float = 0.002,
                  stride: int = 1) -> np.ndarray:
    """(V,) bool: the vertices (every ``stride``-th tested) that lie inside another part of the body.

    ``faces`` must be a closed surface facing outward (a definition's
    ``volume_faces``); ``offset`` metres is how far outside each vertex, along
    its normal, the winding number is taken.
    """
    v = np.asarray(vertices, np.float64)
    used = np.unique(np.asarray(faces))[::stride]
    probe = v[used] + offset * vertex_normals(v, np.asarray(faces))[used]
    out = np.zeros(len(v), bool)
    out[used] = winding_numbers(probe, v, faces) > 0.5
    return out
