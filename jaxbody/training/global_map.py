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

from jaxbody.training.pca import gram_pca

__all__ = ["fit_global"]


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
    components = components * scale  # back to the entries' own units
    design = np.column_stack([x, np.ones(n)])
    coef, *_ = np.linalg.lstsq(design, scores, rcond=None)  # (D + 1, k)
    w = (coef[:d].astype(np.float32) @ components).reshape(d, -1, 9).transpose(1, 0, 2)
    q0 = (mean + coef[d].astype(np.float32) @ components).reshape(-1, 9)
    return w, q0
