"""The body the inverse fit moves, evaluated only where it is needed.

v(x, z) = x @ linear + offset + z @ modes: the method's collapsed map of the
19 standardized features x and the population's residual modes z (in
population standard deviations), then posed by the fit's skeleton
(:mod:`jaxbody.inverse.skeleton`). The Levenberg-Marquardt steps evaluate it
only at the scan's paired vertices and the skeleton's joints (a few thousand
of 13 718 vertices, and 104 joints), which makes each step several times
cheaper; :func:`population_whitening` is the fit's prior on x.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxbody.inverse.skeleton import Skeleton, joint_matrix
from jaxbody.online.maps import features_of

__all__ = ["body", "rows", "rows_body", "joint_rows", "paired", "population_whitening"]


def body(model, method, x, z=None):
    """The fitted body (V, 3), metres, in the training pose, at features x and residual modes z."""
    mm = model.methods[method]
    v = (x @ mm.linear + mm.offset).reshape(-1, 3)
    return v if z is None else v + jnp.tensordot(z, model.residual_modes, axes=1)


def rows(model, method, idx):
    """The body's affine map restricted to vertices idx: (D, n, 3), (n, 3), (K, n, 3)."""
    mm = model.methods[method]
    idx = jnp.asarray(idx)
    return (mm.linear.reshape(mm.linear.shape[0], -1, 3)[:, idx], mm.offset.reshape(-1, 3)[idx],
            model.residual_modes[:, idx])


def rows_body(rows, x, z):
    linear, offset, modes = rows
    return jnp.einsum("d,dnk->nk", x, linear) + offset + jnp.tensordot(z, modes, axes=1)


def joint_rows(model, method, sk: Skeleton):
    """The body's affine map carried to the skeleton's joints: (D, J, 3), (J, 3), (K, J, 3), as :func:`rows`
    (the joints are a fixed linear function of the vertices, so of x and z; formed on the host, once a fit)."""
    mm = model.methods[method]
    heads = joint_matrix(sk, model.n_vertices)

    def at_joints(a):
        a = np.asarray(a, np.float64)
        flat = a.reshape(-1, a.shape[-2], 3).transpose(1, 0, 2).reshape(a.shape[-2], -1)
        out = (heads @ flat).reshape(heads.shape[0], -1, 3).transpose(1, 0, 2)
        return jnp.asarray(out.reshape(*a.shape[:-2], heads.shape[0], 3), jnp.float32)

    return (at_joints(np.asarray(mm.linear).reshape(mm.linear.shape[0], -1, 3)), at_joints(
        np.asarray(mm.offset).reshape(-1, 3)), at_joints(model.residual_modes))


def paired(model, method, pairs, sk: Skeleton, joints):
    """What a solve needs of the body: its map at the paired vertices, their skin rows, and the map at the joints
    (``joints``: :func:`joint_rows`, which do not change with the pairing).

    Evaluating the body at the few thousand paired vertices instead of all of them
    makes each Levenberg-Marquardt step several times cheaper.
    """
    pairs = jnp.asarray(pairs)
    return rows(model, method, pairs), sk.skin_index[pairs], sk.skin_weights[pairs], joints


def population_whitening(model) -> np.ndarray:
    """(19, 19) P with ||P x||^2 = x^T C^-1 x, C the covariance of the training bodies' standardized features.

    The measurements are strongly correlated (a taller body has longer legs), so
    an isotropic prior on x would let the fit reach combinations no body has.
    """
    x = np.asarray(features_of(model, model.train_measurements), np.float64)
    c = np.cov(x, rowvar=False) + 1e-6 * np.eye(x.shape[1])
    return np.linalg.inv(np.linalg.cholesky(c))


