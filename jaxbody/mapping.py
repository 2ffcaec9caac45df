"""Per-facet linear maps from selected features to the deformation gradient.

Each facet f gets Q_f(x) = Q0_f + sum_j x_j W_fj over its masked features x
(standardized), fitted by least squares with intercept (optionally ridge) over
the training bodies; features outside the mask get zero weight. One batched
closed-form solve for all facets.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Bool, Float

from jaxbody.selector import masked_least_squares
from jaxbody.sharding import shard_facets

__all__ = ["fit_facet_maps", "apply_facet_maps"]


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
    solve = jax.jit(jax.vmap(masked_least_squares, in_axes=(None, 0, 0, None)))
    w = np.asarray(solve(gram, c, m, ridge))[:f]
    return w, (q0 - np.einsum("d,fdk->fk", x.mean(0), w)).astype(np.float32)


def apply_facet_maps(w, q0, x):
    """Q (F, 3, 3) for one standardized feature vector x (D,)."""
    return (q0 + jnp.einsum("d,fdk->fk", x, w)).reshape(-1, 3, 3)
