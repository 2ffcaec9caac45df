"""Per-facet deformation gradients (Sumner and Popovic 2004).

For a triangle (v1, v2, v3) the frame is E = [v2 - v1, v3 - v1, v4 - v1] with
the fourth vertex v4 = v1 + n / sqrt(|n|), n = (v2 - v1) x (v3 - v1): the
normal scaled so that it changes like an edge length. The deformation gradient
of a body's facet relative to a template facet is Q = E_body E_template^-1, a
3x3 matrix that maps the template triangle onto the body's.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from jaxbody.memory import committed_empty

__all__ = ["facet_frames", "deformation_gradients", "deformation_gradients_batch", "determinants"]


def facet_frames(vertices: Float[Array, "V 3"], faces: Int[Array, "F 3"]) -> Float[Array, "F 3 3"]:
    """(F, 3, 3) frames E with columns v2 - v1, v3 - v1, scaled normal."""
    v1, v2, v3 = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    e1, e2 = v2 - v1, v3 - v1
    n = jnp.cross(e1, e2)
    n = n / jnp.sqrt(jnp.linalg.norm(n, axis=-1, keepdims=True))
    return jnp.stack([e1, e2, n], axis=-1)


def deformation_gradients(
    vertices: Float[Array, "V 3"], template_inverse_frames: Float[Array, "F 3 3"], faces: Int[Array, "F 3"]
) -> Float[Array, "F 3 3"]:
    """(F, 3, 3) Q = E_body E_template^-1 of one body."""
    e = facet_frames(vertices, faces)
    # The product written out over E's three columns: XLA's CPU batched 3x3 dot is several times slower.
    return sum(e[..., :, j, None] * template_inverse_frames[..., j, None, :] for j in range(3))


def determinants(q: Float[Array, "*B 3 3"]) -> Float[Array, "*B"]:
    """det of 3x3 matrices in closed form (numpy's LU per matrix is far slower on millions of them)."""
    return (q[..., 0, 0] * (q[..., 1, 1] * q[..., 2, 2] - q[..., 1, 2] * q[..., 2, 1])
            - q[..., 0, 1] * (q[..., 1, 0] * q[..., 2, 2] - q[..., 1, 2] * q[..., 2, 0])
            + q[..., 0, 2] * (q[..., 1, 0] * q[..., 2, 1] - q[..., 1, 1] * q[..., 2, 0]))


@jax.jit
def _batch(vertices, inv, faces):
    q = jax.vmap(deformation_gradients, in_axes=(0, None, None))(vertices, inv, faces)
    return q, determinants(q)


def deformation_gradients_batch(
    vertices: Float[np.ndarray, "N V 3"],
    template: Float[np.ndarray, "V 3"],
    faces: Int[np.ndarray, "F 3"],
    *,
    chunk: int = 8,
    with_determinants: bool = False,
):
    """Deformation gradients (N, F, 3, 3) of many bodies, in chunks of bodies (bounded memory), numpy out;
    with_determinants: also their determinants (N, F), the Selector's targets, computed with them."""
    faces = jnp.asarray(faces)
    inv = jnp.linalg.inv(facet_frames(jnp.asarray(template, jnp.float32), faces))
    n = len(vertices)
    # Small chunks: their outputs (a few MB) are reused from the heap, not mapped afresh each time.
    out = committed_empty((n, faces.shape[0], 3, 3), np.float32)
    det = committed_empty((n, faces.shape[0]), np.float32)
    for i in range(0, n, chunk):
        block = np.asarray(vertices[i : i + chunk], dtype=np.float32)
        m = len(block)
        if m < chunk:  # pad, so that every chunk has the one compiled shape
            block = np.concatenate([block, np.repeat(block[-1:], chunk - m, axis=0)])
        q, d = _batch(jnp.asarray(block), inv, faces)
        out[i : i + m], det[i : i + m] = np.asarray(q)[:m], np.asarray(d)[:m]
    return (out, det) if with_determinants else out
