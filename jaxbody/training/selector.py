"""The Selector: per-facet recursive feature elimination (RFE).

For every facet, det(Q) of the training bodies is regressed linearly (with
intercept) on the 19 standardized features; the feature with the smallest
absolute weight is dropped and the regression refitted, until k remain. All
facets run at once: one vmap-ed, closed-form masked least-squares solve per
elimination step, no loop over facets. The solves are float64 so that near
ties are broken as an independent float64 implementation (sklearn) breaks them.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Bool, Float

from jaxbody.precision import float64
from jaxbody.training.sharding import shard_facets

__all__ = ["rfe_masks", "masked_least_squares"]


def masked_least_squares(gram, cross, mask, ridge=0.0):
    """Least squares restricted to the features in mask, for one facet.

    Solves (M G M + diag(1 - m) + ridge M) b = M c, whose solution is the
    regression on the masked features, with zeros elsewhere.

    Args:
        gram: (D, D) X^T X of the centred features.
        cross: (D, T) X^T Y of the centred targets.
        mask: (D,) bool.
    """
    m = mask.astype(gram.dtype)
    a = gram * m[:, None] * m[None, :] + jnp.diag(1.0 - m) + ridge * jnp.diag(m)
    return jnp.linalg.solve(a, cross * m[:, None])


@jax.jit
def _rfe_step(gram, cross, mask):
    coef = jax.vmap(masked_least_squares, in_axes=(None, 0, 0))(gram, cross, mask)[..., 0]
    score = jnp.where(mask, jnp.abs(coef), jnp.inf)
    drop = jnp.argmin(score, axis=1)
    return mask & ~jax.nn.one_hot(drop, mask.shape[1], dtype=bool)


def rfe_masks(
    features: Float[np.ndarray, "N D"], targets: Float[np.ndarray, "N F"], k: int = 9
) -> Bool[np.ndarray, "F D"]:
    """Relevance masks (F, D): the k features RFE keeps for each target column.

    Args:
        features: (N, D) features (standardized inside: RFE ranks standardized weights).
        targets: (N, F) one regression target per facet (det Q).
        k: features to keep, 1 <= k <= D.
    """
    x = np.asarray(features, np.float64)
    y = np.asarray(targets, np.float64)
    n, d = x.shape
    if not 1 <= k <= d:
        raise ValueError(f"k must be between 1 and {d}, got {k}")
    if y.shape[0] != n:
        raise ValueError(f"features have {n} rows but targets {y.shape[0]}")
    x = (x - x.mean(0)) / np.where(x.std(0) > 0, x.std(0), 1.0)
    yc = y - y.mean(0)
    with float64():
        gram = jnp.asarray(x.T @ x)
        cross, mask, f = shard_facets((yc.T @ x)[:, :, None], np.ones((y.shape[1], d), bool))
        for _ in range(d - k):
            mask = _rfe_step(gram, cross, mask)
        return np.asarray(mask)[:f]
