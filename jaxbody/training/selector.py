"""The Selector: per-facet recursive feature elimination (RFE).

For every facet, det(Q) of the training bodies is regressed linearly (with
intercept) on the 19 standardized features; the feature with the smallest
absolute weight is dropped and the regression refitted, until k remain. (With
several targets per facet, such as the 9 entries of Q, a feature's weight is
the sum of its squared coefficients over the targets, as scikit-learn's RFE
ranks a multi-output regression.) All facets run at once, no loop over facets.

Every facet regresses on the same standardized features, so the normal
matrices differ only by which features are left: each facet keeps the inverse
of its remaining features' Gram matrix, and dropping feature j is a rank-one
downdate of it (:func:`downdate`, the Schur complement), O(D^2) a facet where
a fresh solve (:func:`masked_least_squares`, kept as the reference the tests
compare with) is O(D^3) and, batched on a CPU, many times slower. Both are
float64, so that near ties are broken as an independent float64
implementation (sklearn) breaks them.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Bool, Float, Int

from jaxbody.precision import float64
from jaxbody.training.sharding import shard_facets

__all__ = ["rfe_masks", "rfe_ranking", "masked_least_squares", "downdate"]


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


def downdate(inverse: Float[jnp.ndarray, "D D"], j) -> Float[jnp.ndarray, "D D"]:
    """From the inverse of a symmetric matrix, the inverse of it without row and column j (which become 0)."""
    col = inverse[:, j]
    keep = (jnp.arange(inverse.shape[0]) != j).astype(inverse.dtype)
    return (inverse - jnp.outer(col, col) / inverse[j, j]) * keep[:, None] * keep[None, :]


@jax.jit
def _rfe_step(inverse, cross, mask):
    coef = jnp.einsum("fij,fjt->fit", inverse, cross)  # each facet's regression on its remaining features
    score = jnp.where(mask, jnp.square(coef).sum(-1), jnp.inf)
    drop = jnp.argmin(score, axis=1)
    return jax.vmap(downdate)(inverse, drop), mask & ~jax.nn.one_hot(drop, mask.shape[1], dtype=bool)


def rfe_ranking(features: Float[np.ndarray, "N D"], targets, k: int = 1) -> Int[np.ndarray, "F D"]:
    """RFE rankings (F, D) as scikit-learn's ``ranking_``: 1 for the k features kept, then k + 1 for the last
    one dropped, and so on up to D - k + 1 for the first one dropped.

    Args:
        features: (N, D) features (standardized inside: RFE ranks standardized weights).
        targets: (N, F) one regression target per facet (det Q), or (N, F, T) several.
        k: eliminate down to k features (k = 1 gives the whole elimination order).
    """
    x = np.asarray(features, np.float64)
    y = np.asarray(targets)
    y = y.astype(np.float64) if y.ndim == 2 else y
    n, d = x.shape
    if not 1 <= k <= d:
        raise ValueError(f"k must be between 1 and {d}, got {k}")
    if y.shape[0] != n or y.ndim not in (2, 3):
        raise ValueError(f"targets must be (N, F) or (N, F, T) with N = {n} rows, got {y.shape}")
    x = (x - x.mean(0)) / np.where(x.std(0) > 0, x.std(0), 1.0)
    if y.ndim == 2:
        cross = ((y - y.mean(0)).T @ x)[:, :, None]
    else:
        # Several targets per facet ((N, F, T), e.g. 1.3 GB of float32 deformations): X^T (Y - mean Y) is X^T Y
        # (the columns of X have mean 0), in the targets' own precision rather than a float64 copy.
        t = np.asarray(targets)
        cross = np.einsum("nft,nd->fdt", t, x.astype(t.dtype), optimize=True).astype(np.float64)
    with float64():
        inverse = np.broadcast_to(np.linalg.inv(x.T @ x), (y.shape[1], d, d))
        cross, mask, inverse, f = shard_facets(cross, np.ones((y.shape[1], d), bool), inverse)
        rank = np.ones((y.shape[1], d), np.int32)
        for step in range(d - k):
            inverse, new = _rfe_step(inverse, cross, mask)
            dropped = np.asarray(mask & ~new)[:f]
            rank[dropped] = d - k + 1 - step
            mask = new
        return rank


def rfe_masks(features: Float[np.ndarray, "N D"], targets, k: int = 9) -> Bool[np.ndarray, "F D"]:
    """Relevance masks (F, D): the k features RFE keeps for each facet (targets (N, F) or (N, F, T))."""
    return rfe_ranking(features, targets, k) == 1
