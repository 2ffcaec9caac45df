"""The inverse fit's residual, with its Jacobian in closed form.

For fixed pairs (scan point p_i with body vertex j_i, normal n_i, robust
weight u_i) the residual of y = (w, t, x, z, theta) is

    d_i = R(w) p_i + t - a_i(s, theta),   s = (x, z)
    r   = [u_i n_i . d_i ;  0.1 u_i d_i ;  priors]

with a_i the body posed by the fit's skeleton (:mod:`jaxbody.inverse.skeleton`)
at vertex j_i. The body and its joints are affine in s and, given theta, posing
is linear in the two together, so the Jacobian in s is the paired rows of the
body's map and the joints' map posed as theta poses the body: one batched
blend. Forward-mode differentiation through the body would push all ~110
tangents through the (83, P, 3) map instead, about ten times the cost of the
whole Levenberg-Marquardt step it serves; a ``jax.custom_jvp`` hands Optimistix
the closed form (theta's few columns are forward-mode through the blend
alone). :func:`limb_pose_priors` sets each bone's rotation prior from what the
scan shows of it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxbody.data.mesh_graph import vertex_areas
from jaxbody.deformation.articulation import rotation_matrix
from jaxbody.inverse.skeleton import Skeleton, blend
from jaxbody.model.body_model import BodyModel

__all__ = ["make_residuals", "limb_pose_priors", "limb_visibility", "TILT_PRIOR", "POSE_PRIOR", "UNSEEN_POSE_PRIOR",
           "POINT_WEIGHT"]

TILT_PRIOR = 1.0  # weight of the tilt (rotation about the horizontal axes, radians) left once stood up
POSE_PRIOR = 0.02  # weight of each bone's rotation (radians) about its joint, where the scan shows what it moves
# The same for the elbows and knees (a bone whose name ends so). Standing scans of another body model bend the
# knees 8-27 degrees at POSE_PRIOR, explaining its leg shape by a pose; tools/derive_joint_prior.py (docs/
# joint_prior.md) studies stiffer values on validation scans. Kept at POSE_PRIOR: its choice (0.2) gains 1.6 mm on
# warped SPRING scans but leaves posed bodies at 2.9 mm (goal 3) and a 30 degree elbow of the test model bent 17.
JOINT_PRIOR = POSE_PRIOR
POINT_WEIGHT = 0.1  # of the point-to-point term beside the point-to-plane one (keeps sliding in check)
LIMB_NEAR = 0.1  # metres: a scan point paired with a vertex a bone moves, this close, is the bone's
LIMB_SEEN = 0.3  # of the points what a bone moves would get by its area, below which its turn is not fitted
UNSEEN_POSE_PRIOR = 2.0  # a bone's rotation prior where the scan does not show what it moves: held at rest

_d_rotation = jax.jacfwd(rotation_matrix)  # (3, 3, 3): d R_ij / d w_k


def _basis(rows) -> tuple[Float[Array, "P 3 S"], Float[Array, "P 3"]]:
    linear, offset, modes = rows
    return jnp.concatenate([linear, modes], axis=0).transpose(1, 2, 0), offset


def _value_and_jacobian(y, data):
    w, t, x, z, theta = y
    sk, rows, skin_index, skin_weights, joint_rows, points, normals, weights, whitening, prior, pose_prior = data
    basis, offset = _basis(rows)  # (P, 3, S)
    joint_basis, joint_offset = _basis(joint_rows)  # (J, 3, S)
    s = jnp.concatenate([x, z])

    def pose(vertices, heads, th):
        return blend(sk, skin_index, skin_weights, vertices, heads, th)

    b, heads = basis @ s + offset, joint_basis @ s + joint_offset
    a = pose(b, heads, theta)
    n_points, n_limbs = points.shape[0], theta.shape[0]
    # Linear in (vertices, heads) for this theta: each column of s posed on its own.
    jac_s = jax.vmap(lambda bv, hv: pose(bv, hv, theta), in_axes=2, out_axes=2)(basis, joint_basis)
    jac_theta = jax.jacfwd(lambda th: pose(b, heads, th))(theta).reshape(n_points, 3, 3 * n_limbs)
    rw, d_rw = rotation_matrix(w), _d_rotation(w)
    d = points @ rw.T + t - a
    jac_d = jnp.concatenate([jnp.einsum("ijm,pj->pim", d_rw, points), jnp.broadcast_to(jnp.eye(3), (n_points, 3, 3)),
                             -jac_s, -jac_theta], axis=2)  # (P, 3, 6 + S + 3 L)
    plane = jnp.sum(d * normals, axis=1)
    jac_plane = jnp.einsum("pi,pim->pm", normals, jac_d)
    u_plane, u_point = weights[:n_points], weights[n_points:].reshape(n_points, 3)
    n_s, n_x = s.shape[0], x.shape[0]
    n_y = 6 + n_s + 3 * n_limbs
    prior_rows = jnp.zeros((n_s + 2 + 3 * n_limbs, n_y))
    prior_rows = prior_rows.at[:n_x, 6:6 + n_x].set(prior * whitening)
    prior_rows = prior_rows.at[n_x:n_s, 6 + n_x:6 + n_s].set(prior * jnp.eye(n_s - n_x))
    prior_rows = prior_rows.at[n_s:n_s + 2, :2].set(TILT_PRIOR * jnp.eye(2))
    prior_rows = prior_rows.at[n_s + 2:, 6 + n_s:].set(jnp.diag(jnp.repeat(pose_prior, 3)))
    value = jnp.concatenate([u_plane * plane, POINT_WEIGHT * (u_point * d).ravel(),
                             prior * (whitening @ x), prior * z, TILT_PRIOR * w[:2],
                             jnp.repeat(pose_prior, 3) * theta.ravel()])
    jac = jnp.concatenate([u_plane[:, None] * jac_plane,
                           POINT_WEIGHT * (u_point[:, :, None] * jac_d).reshape(3 * n_points, n_y), prior_rows])
    return value, jac


def _flat(y):
    w, t, x, z, theta = y
    return jnp.concatenate([w, t, x, z, theta.ravel()])


@jax.custom_jvp
def _residuals(y, data):
    return _value_and_jacobian(y, data)[0]


@_residuals.defjvp
def _residuals_jvp(primals, tangents):
    y, data = primals
    dy, _ = tangents  # the pairing data are constants of each solve
    value, jac = _value_and_jacobian(y, data)
    return value, jac @ _flat(dy)


def make_residuals(sk: Skeleton, paired, points, normals, weights, whitening, prior, pose_prior):
    """The residual function r(y, args) of one ICP round's pairing, for ``optimistix.least_squares``.

    sk: the fit's skeleton; paired: :func:`jaxbody.inverse.body.paired`'s (rows,
    skin index, skin weights, joint rows); points (P, 3) metres in the model frame
    before the rigid motion; normals (P, 3) of the paired vertices; weights (4P,)
    robust weights of the plane then point rows; whitening (19, 19); prior the
    shape prior's weight; pose_prior (L,) each posed bone's rotation prior weight.
    """
    data = jax.lax.stop_gradient((sk, *paired, points, normals, weights, whitening, prior, pose_prior))
    return lambda y, _: _residuals(y, data)


def limb_visibility(model: BodyModel, sk: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """What :func:`limb_pose_priors` needs of the model, on the host, made once a fit:
    ``(on_limb (L, V) bool, area_share (L,), seen_prior (L,))``, the vertices each posed bone moves (nearly
    wholly) and no posed bone below it does (the upper arm for the shoulder: it shows the shoulder's turn when the
    forearm is out of view), their share of the surface's area, and the bone's prior where the scan shows them
    (JOINT_PRIOR for an elbow or knee, POSE_PRIOR else, read when called)."""
    vertex_area = vertex_areas(np.asarray(model.template), np.asarray(model.faces))
    reach = np.asarray(sk.reach)
    below = np.zeros_like(reach)
    for row, bone in enumerate(sk.posed):
        for other, b in enumerate(sk.posed):
            while b > 0 and b != bone:
                b = sk.parents[b]
            if other != row and b == bone:  # a posed bone below this one
                below[row] = np.maximum(below[row], reach[other])
    on_limb = reach - below > 0.9
    seen_prior = np.array([JOINT_PRIOR if n.endswith(("elbow", "knee")) else POSE_PRIOR for n in sk.names])
    return on_limb, (on_limb * vertex_area).sum(1) / vertex_area.sum(), seen_prior


def limb_pose_priors(visibility: tuple[np.ndarray, np.ndarray], idx: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """(L,) each posed bone's rotation prior weight: its seen prior (:func:`limb_visibility`) where the scan
    shows what it moves, stiff where it does not.

    visibility: :func:`limb_visibility` of the model; idx (P,) the vertex each (evenly
    thinned) scan point is paired with, dist (P,) its distance (metres).

    A limb the scan has (almost) no points of cannot be posed from it, and a weak prior
    lets it swing wherever the other terms push it; the fit then keeps it at the
    population's pose instead. Seen: the scan points paired with the limb (within
    LIMB_NEAR, so a limb held at another angle than the body's still counts) are at
    least LIMB_SEEN of what the limb's share of the surface would get (the scan is
    thinned evenly, so points go by area).
    """
    on_limb, area_share, seen_prior = visibility
    paired = (on_limb[:, idx] & (dist < LIMB_NEAR)).sum(1)
    return np.where(paired >= LIMB_SEEN * len(idx) * area_share, seen_prior, UNSEEN_POSE_PRIOR)
