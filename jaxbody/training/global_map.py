"""The global mapping baseline (Allen et al. 2003): one PCA of the whole body's deformations.

All facets' deformation gradients of a training body form one vector; its
principal components span the body space, and one linear map takes the 19
standardized features to the PCA coefficients. As the Zeng, Fu and Chao
release builds it, every deformation entry is first standardized across the
training bodies (minus its mean, over its std); ``standardize=False`` is our
variant, a PCA of the raw entries (method ``global_raw``). Affine in the features, like
the per-facet methods, so it collapses to the same vertex basis
(:mod:`jaxbody.training.collapse`).
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

from jaxbody.memory import committed_empty
from jaxbody.training.pca import gram_pca

__all__ = ["fit_global", "fit_global_pair"]


def fit_global(features: Float[np.ndarray, "N D"], deformations: Float[np.ndarray, "N F 3 3"],
               n_components: int = 10, *, standardize: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Fit the global map. Returns (W (F, D, 9), Q0 (F, 9)) float32 numpy, the affine form of the facet maps.

    Q(x) = mean + s * ((x A + a0) C), with s the per-entry std (1 when not
    standardizing; an entry constant over the bodies keeps s = 1), C the PCA
    components of the (standardized) entries and [A; a0] the least-squares map
    from the features to the PCA coefficients.
    """
    x = np.asarray(features, np.float64)
    n, d = x.shape
    q = np.asarray(deformations, np.float32).reshape(n, -1)
    mean = q.mean(axis=0, dtype=np.float64).astype(np.float32)
    scale = np.ones_like(mean)
    if standardize:
        std = q.std(axis=0, dtype=np.float64).astype(np.float32)
        scale = np.where(std > 0, std, 1.0).astype(np.float32)
    components, scores, _ = gram_pca((q - mean) / scale, n_components)
    return _affine(x, mean, components * scale, scores)  # components back in the entries' own units


def fit_global_pair(features: Float[np.ndarray, "N D"], deformations: Float[np.ndarray, "N F 3 3"],
                    n_components: int = 10) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """``(fit_global(..., standardize=True), fit_global(..., standardize=False))``, sharing one pass over the
    deformations (1.3 GB for the default population): centred once, then scaled in place."""
    x = np.asarray(features, np.float64)
    n, d = x.shape
    q = np.asarray(deformations, np.float32).reshape(n, -1)
    mean = q.mean(axis=0, dtype=np.float64).astype(np.float32)
    centred = np.subtract(q, mean, out=committed_empty(q.shape, np.float32))
    raw = _affine(x, mean, *gram_pca(centred, n_components)[:2])
    std = np.sqrt(np.einsum("ij,ij->j", centred, centred) / n)
    scale = np.where(std > 0, std, 1.0).astype(np.float32)
    centred /= scale
    components, scores, _ = gram_pca(centred, n_components)
    return _affine(x, mean, components * scale, scores), raw


def _affine(x, mean, components, scores):
    """(W (F, D, 9), Q0 (F, 9)) from the PCA of the entries and the least-squares map onto its scores."""
    n, d = x.shape
    coef, *_ = np.linalg.lstsq(np.column_stack([x, np.ones(n)]), scores, rcond=None)  # (D + 1, k)
    w = (coef[:d].astype(np.float32) @ components).reshape(d, -1, 9).transpose(1, 0, 2)
    return w, (mean + coef[d].astype(np.float32) @ components).reshape(-1, 9)
