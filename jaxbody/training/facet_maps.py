"""Per-facet linear maps from selected features to the deformation gradient.

Each facet f gets Q_f(x) = Q0_f + sum_j x_j W_fj over its masked features x
(standardized), fitted by least squares with intercept (optionally ridge) over
the training bodies; features outside the mask get zero weight. One batched
closed-form solve for all facets. (The maps are evaluated online by
:func:`jaxbody.online.maps.apply_facet_maps`.)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Bool, Float

from jaxbody.training.selector import masked_least_squares
from jaxbody.training.sharding import shard_facets

__all__ = ["fit_facet_maps"]

# Built once: a jit made inside fit_facet_maps would compile again on every call.
_solve_all = jax.jit(jax.vmap(masked_least_squares, in_axes=(None, 0, 0, None)))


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
    gram = jnp.asarray(x.T @ x / n, jnp.float32)
    c, m, f = shard_facets(cross.astype(np.float32), np.asarray(masks))
    w = np.asarray(_solve_all(gram, c, m, jnp.float32(ridge)))[:f]
    return w, (q0 - np.einsum("d,fdk->fk", x.mean(0), w)).astype(np.float32)
