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

__all__ = ["facet_frames", "deformation_gradients", "deformation_gradients_batch"]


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
    return facet_frames(vertices, faces) @ template_inverse_frames


@jax.jit
def _batch(vertices, inv, faces):
    return jax.vmap(deformation_gradients, in_axes=(0, None, None))(vertices, inv, faces)


def deformation_gradients_batch(
    vertices: Float[np.ndarray, "N V 3"],
    template: Float[np.ndarray, "V 3"],
    faces: Int[np.ndarray, "F 3"],
    *,
    chunk: int = 64,
) -> Float[np.ndarray, "N F 3 3"]:
    """Deformation gradients of many bodies, in chunks of bodies (bounded memory). numpy out."""
    faces = jnp.asarray(faces)
    inv = jnp.linalg.inv(facet_frames(jnp.asarray(template, jnp.float32), faces))
    n = len(vertices)
    out = np.empty((n, faces.shape[0], 3, 3), dtype=np.float32)
    for i in range(0, n, chunk):
        block = np.asarray(vertices[i : i + chunk], dtype=np.float32)
        m = len(block)
        if m < chunk:  # pad, so that every chunk has the one compiled shape
            block = np.concatenate([block, np.repeat(block[-1:], chunk - m, axis=0)])
        out[i : i + m] = np.asarray(_batch(jnp.asarray(block), inv, faces))[:m]
    return out
