"""Principal components through the Gram matrix: the one PCA of the offline stage.

Both PCAs jaxbody fits (the global baseline's over all facets' deformations,
and the residual shape modes over all vertices) have far fewer samples N than
dimensions, so they diagonalize the (N, N) Gram matrix instead of the (D, D)
covariance. The products run in the samples' own dtype (the residual modes
pass float64: a Gram entry sums ~1e5 products; the global baseline's 1.3 GB of
float32 deformations stays float32), the eigendecomposition in float64.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

__all__ = ["gram_pca"]


def gram_pca(centred: Float[np.ndarray, "N D"], k: int, *, rel_tol: float = 1e-12):
    """The k leading principal directions of already-centred rows.

    Args:
        centred: (N, D) samples, each column of mean zero.
        k: how many components; at most N - 1 are returned (N centred samples
            span no more), and directions with no variance (eigenvalue below
            rel_tol times the largest) are dropped.

    Returns:
        (components (K, D) orthonormal rows in the input's dtype, scores (N, K)
        = centred @ components.T and singular values (K,) in float64), in
        decreasing order of variance.
    """
    x = np.asarray(centred)
    n = x.shape[0]
    if k < 0:
        raise ValueError(f"k must be >= 0, got {k}")
    evals, evecs = np.linalg.eigh((x @ x.T).astype(np.float64))
    order = np.argsort(evals)[::-1][: min(k, max(n - 1, 0))]
    order = order[evals[order] > rel_tol * max(float(evals.max(initial=0.0)), 1e-300)]
    s = np.sqrt(evals[order])
    u = evecs[:, order]
    return (u / s).T.astype(x.dtype) @ x, u * s, s
