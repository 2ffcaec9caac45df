"""Limb articulation: the pose freedoms of the inverse fit.

The model's bodies all stand in the training pose. A scan rarely holds its
arms or legs at exactly that angle, and a shape space cannot turn a limb: each
arm is therefore also rotated, as one rigid piece, about its shoulder, and
each leg about its hip,

    v_i <- v_i + sum_l a_li (R(theta_l) (v_i - c_l) + c_l - v_i),

with a_li in [0, 1] the vertex's share of limb l (1 on it, 0 on the body,
blended across the joint so the surface stays whole) and c_l the centre of
the joint ring, the loop where limb and torso meet (so it moves with the
body's shape). Both come from the topology's 16-part facet labelling
(:mod:`jaxbody.training.body_parts`), which every training source has. An arm
and a leg share no vertex, and where the two legs meet (the crotch) their
blended shares add up to at most one (:func:`check_limbs` says so of a
topology), so the turns add without one undoing another.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from jaxtyping import Array, Float

from jaxbody.data.mesh_graph import laplacian

__all__ = ["arm_weights", "leg_weights", "check_limbs", "articulate", "articulate_about", "unarticulate",
           "rotation_matrix", "ARM_PARTS", "LEG_PARTS", "TORSO_PART", "HIP_PART"]

# Facet part indices (jaxbody.training.body_parts: 4 + 2 k + side): upper arm, forearm, hand per side.
ARM_PARTS = ((4, 6, 8), (5, 7, 9))
TORSO_PART = 1  # the chest part, which the upper arms join
# Thigh, calf, foot per side; the legs join the hip part.
LEG_PARTS = ((10, 12, 14), (11, 13, 15))
HIP_PART = 3
BLEND_STEPS = 6  # rounds of neighbour averaging that soften each joint's seam


def arm_weights(faces: np.ndarray, facet_parts: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-vertex arm shares and shoulder rings of a topology.

    Args:
        faces: (F, 3) triangles.
        facet_parts: (F,) part index of each facet (16 parts, see ARM_PARTS).
        n_vertices: V.

    Returns:
        (2, V) float32 arm shares a (left, right), and (2, V) float32 ring
        weights r (each row sums to 1; r @ vertices is the shoulder centre).
    """
    return _limb_weights(faces, facet_parts, n_vertices, ARM_PARTS, TORSO_PART, "arms", "torso")


def leg_weights(faces: np.ndarray, facet_parts: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`arm_weights` for the legs (LEG_PARTS, joining HIP_PART): (2, V) leg shares and (2, V) hip rings."""
    return _limb_weights(faces, facet_parts, n_vertices, LEG_PARTS, HIP_PART, "legs", "hip")


def check_limbs(shares: np.ndarray) -> None:
    """Refuse limb shares (L, V) that add up to more than one at a vertex: the limbs' turns would compound there."""
    total = np.asarray(shares, np.float64).sum(0)
    if total.max() > 1.0 + 1e-5:
        raise ValueError(f"the limbs' shares add up to {total.max():.3f} at vertex {int(total.argmax())} (at most 1): "
                         "two limbs' parts touch there; the part labels of the topology need a part between them")


def _limb_weights(faces, facet_parts, n_vertices, limbs, junction, limb_name, junction_name):
    faces = np.asarray(faces, np.int64)
    facet_parts = np.asarray(facet_parts)
    if facet_parts.shape != (len(faces),):
        raise ValueError(f"facet_parts must have one entry per face ({len(faces)}), got {facet_parts.shape}")
    incidence = sp.coo_matrix((np.ones(faces.size), (faces.ravel(), np.repeat(np.arange(len(faces)), 3))),
                              shape=(n_vertices, len(faces))).tocsr()
    degree = np.maximum(np.asarray(incidence.sum(1)).ravel(), 1.0)
    lap = laplacian(faces, n_vertices)
    degree_v = lap.diagonal()
    adj = sp.diags(1.0 / np.maximum(degree_v, 1.0)) @ (sp.diags(degree_v) - lap)  # row-normalized A = D - L
    torso = incidence @ (facet_parts == junction).astype(np.float64) > 0
    shares, rings = [], []
    for parts in limbs:
        on_limb = np.isin(facet_parts, parts).astype(np.float64)
        if not on_limb.any():
            raise ValueError(f"no facet carries the parts {parts}: the topology's part labels lack {limb_name}")
        a = incidence @ on_limb / degree  # 1 inside the limb, a fraction on its border
        ring = (a > 0) & torso
        if not ring.any():
            raise ValueError(f"the {limb_name}' parts {parts} do not meet the {junction_name} part {junction}")
        for _ in range(BLEND_STEPS):
            a = 0.5 * a + 0.5 * (adj @ a)
        shares.append(a)
        rings.append(ring / ring.sum())
    return np.asarray(shares, np.float32), np.asarray(rings, np.float32)


def rotation_matrix(w: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """Rodrigues: the rotation matrix of rotation vector w (radians), smooth at 0."""
    theta2 = jnp.sum(w * w)
    theta = jnp.sqrt(theta2 + 1e-24)
    k = jnp.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    a = jnp.where(theta2 > 1e-12, jnp.sin(theta) / theta, 1.0 - theta2 / 6)
    b = jnp.where(theta2 > 1e-12, (1 - jnp.cos(theta)) / theta2, 0.5 - theta2 / 24)
    return jnp.eye(3) + a * k + b * (k @ k)


def articulate(
    vertices: Float[Array, "V 3"], shares: Float[Array, "L V"], rings: Float[Array, "L V"],
    theta: Float[Array, "L 3"],
) -> Float[Array, "V 3"]:
    """The body with each limb l turned by rotation vector theta[l] (radians) about its joint centre."""
    return articulate_about(vertices, shares, rings @ vertices, theta)


def articulate_about(
    vertices: Float[Array, "P 3"], shares: Float[Array, "L P"], centres: Float[Array, "L 3"],
    theta: Float[Array, "L 3"],
) -> Float[Array, "P 3"]:
    """:func:`articulate` for any subset of a body's vertices, given its joint centres."""
    out = vertices
    for s in range(shares.shape[0]):
        turned = (vertices - centres[s]) @ rotation_matrix(theta[s]).T + centres[s]
        out = out + shares[s][:, None] * (turned - vertices)
    return out


def unarticulate(
    vertices: Float[Array, "V 3"], shares: Float[Array, "L V"], centres: Float[Array, "L 3"],
    theta: Float[Array, "L 3"],
) -> Float[Array, "V 3"]:
    """The inverse of :func:`articulate_about`: the body with its limbs turned back to the training pose.

    Turning maps v to v + sum_s a_s (R_s - I)(v - c_s), an affine map per vertex,
    so each vertex is solved back exactly (also in the blended shoulder seam,
    where a plain turn by -theta would not undo it): M v = v' + sum_s a_s
    (R_s - I) c_s with M = I + sum_s a_s (R_s - I).
    """
    eye = jnp.eye(3)
    limbs = range(shares.shape[0])
    turns = [rotation_matrix(theta[s]) - eye for s in limbs]
    m = eye + sum(shares[s][:, None, None] * turns[s] for s in limbs)
    rhs = vertices + sum(shares[s][:, None] * (turns[s] @ centres[s]) for s in limbs)
    return jnp.linalg.solve(m, rhs[..., None])[..., 0]
