"""Per-facet linear maps from selected features to the deformation gradient.

Each facet f gets Q_f(x) = Q0_f + sum_j x_j W_fj over its masked features x
(standardized), fitted by least squares with intercept (optionally ridge) over
the training bodies; features outside the mask get zero weight. One batched
closed-form solve for all facets: the features' Gram matrix is the same for
every facet, so its inverse is computed once and restricted to each facet's
features by downdates (float64; :mod:`jaxbody.training.selector`). (The maps are evaluated online by
:func:`jaxbody.online.maps.apply_facet_maps`.)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Bool, Float

from jaxbody.precision import float64
from jaxbody.training.selector import downdate
from jaxbody.training.sharding import shard_facets

__all__ = ["fit_facet_maps"]

@jax.jit
def _solve_all(inverse, cross, masks):
    """Each facet's coefficients (F, D, 9): the shared inverse restricted to the facet's features by one
    downdate per feature left out (:func:`jaxbody.training.selector.downdate`), times the facet's X^T Q."""
    def restricted(mask):
        return jax.lax.fori_loop(0, mask.shape[0], lambda j, inv: jnp.where(mask[j], inv, downdate(inv, j)), inverse)

    return jnp.einsum("fij,fjk->fik", jax.vmap(restricted)(masks), cross)


def fit_facet_maps(
    features: Float[np.ndarray, "N D"],
    deformations: Float[np.ndarray, "N F 3 3"],
    masks: Bool[np.ndarray, "F D"],
    *,
    ridge: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Fit (W (F, D, 9), Q0 (F, 9)) for features already standardized (zero mean).

    ridge is added to the diagonal of X^T X / N (so it is scale-free).
    """
    x = np.asarray(features, np.float64)
    n, d = x.shape
    q = np.asarray(deformations, np.float32).reshape(n, -1, 9)
    q0 = q.mean(axis=0, dtype=np.float64)
    # X^T (Q - Q0) for all facets: (F, D, 9); X has zero mean so Q0 drops out.
    cross = np.einsum("nd,nfk->fdk", x.astype(np.float32), q, optimize=True) / n
    cross = cross - x.mean(0)[None, :, None] * q0[:, None, :]
    inverse = np.linalg.inv(x.T @ x / n + ridge * np.eye(d))  # the ridge of the masked features, restricted
    masks = np.asarray(masks)
    with float64():
        if masks.all():  # every facet on every feature: one product
            w = np.einsum("ij,fjk->fik", inverse, cross)
        else:
            c, m, f = shard_facets(cross.astype(np.float64), masks)
            w = np.asarray(_solve_all(jnp.asarray(inverse), c, m))[:f]
    w = w.astype(np.float32)
    return w, (q0 - np.einsum("d,fdk->fk", x.mean(0), w)).astype(np.float32)
