"""The body the inverse fit moves, evaluated only where it is needed.

v(x, z, theta) = A(x @ linear + offset + z @ modes; theta): the method's
collapsed map of the 19 standardized features x, the population's residual
modes z (in population standard deviations) and each limb turned about its
joint by rotation vector theta (LIMBS: the arms about the shoulders, the legs
about the hips; :mod:`jaxbody.deformation.articulation`). The
Levenberg-Marquardt steps evaluate it only at the scan's paired vertices and
the joint rings (a few thousand of 13 718), which makes each step several
times cheaper; :func:`population_whitening` is the fit's prior on x.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxbody.deformation.articulation import articulate
from jaxbody.online.maps import features_of

__all__ = ["body", "limbs", "rows", "rows_body", "joint_rows", "paired", "population_whitening", "LIMBS"]

LIMBS = ("left arm", "right arm", "left leg", "right leg")  # the rows of theta


def limbs(model) -> tuple:
    """(4, V) limb shares and (4, V) joint-ring weights of the model, in LIMBS order."""
    return (jnp.concatenate([model.arm_shares, model.leg_shares]),
            jnp.concatenate([model.shoulder_rings, model.hip_rings]))


def body(model, method, x, z=None, theta=None):
    """The fitted body (V, 3) at features x, residual modes z and limb rotations theta (4, 3) radians."""
    mm = model.methods[method]
    v = (x @ mm.linear + mm.offset).reshape(-1, 3)
    if z is not None:
        v = v + jnp.tensordot(z, model.residual_modes, axes=1)
    return v if theta is None else articulate(v, *limbs(model), theta)


def rows(model, method, idx):
    """The body's affine map restricted to vertices idx: (D, n, 3), (n, 3), (K, n, 3)."""
    mm = model.methods[method]
    idx = jnp.asarray(idx)
    return (mm.linear.reshape(mm.linear.shape[0], -1, 3)[:, idx], mm.offset.reshape(-1, 3)[idx],
            model.residual_modes[:, idx])


def rows_body(rows, x, z):
    linear, offset, modes = rows
    return jnp.einsum("d,dnk->nk", x, linear) + offset + jnp.tensordot(z, modes, axes=1)


def joint_rows(model, method):
    """The body's map and ring weights at the joint-ring vertices only (they do not change with the pairing)."""
    rings = limbs(model)[1]
    ring = jnp.asarray(np.nonzero(np.asarray(rings).sum(0) > 0)[0])
    return rows(model, method, ring), rings[:, ring]


def paired(model, method, pairs, ring):
    """What a solve needs of the body: its map at the paired vertices and at the joint rings.

    Evaluating the body at the few thousand paired vertices instead of all of them
    makes each Levenberg-Marquardt step several times cheaper.
    """
    return (rows(model, method, pairs), limbs(model)[0][:, jnp.asarray(pairs)], *ring)


def population_whitening(model) -> np.ndarray:
    """(19, 19) P with ||P x||^2 = x^T C^-1 x, C the covariance of the training bodies' standardized features.

    The measurements are strongly correlated (a taller body has longer legs), so
    an isotropic prior on x would let the fit reach combinations no body has.
    """
    x = np.asarray(features_of(model, model.train_measurements), np.float64)
    c = np.cov(x, rowvar=False) + 1e-6 * np.eye(x.shape[1])
    return np.linalg.inv(np.linalg.cholesky(c))


