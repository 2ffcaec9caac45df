"""The population's shape beyond the 19 measurements: principal residual modes.

The collapsed RFE body v(x) = x @ linear + offset carries what the 19
measurements explain. Each training body differs from the body of its own
measurements by a residual (where fat sits, the set of the shoulders, the
shape of a calf), and those residuals are far from arbitrary: a few dozen
principal components hold nearly all of them. Scaled to one population
standard deviation they make a Gaussian shape space,

    v(x, z) = v(x) + z @ modes,        z ~ N(0, I),

that the inverse fit (:mod:`jaxbody.inverse`) searches. Unlike smooth mesh
modes, these move vertices only as bodies do, so a fit to a partial scan
completes the unseen side the way the population does.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

__all__ = ["residual_modes"]


def residual_modes(
    vertices: Float[np.ndarray, "N V 3"],
    x: Float[np.ndarray, "N D"],
    linear: Float[np.ndarray, "D 3V"],
    offset: Float[np.ndarray, " 3V"],
    k: int,
) -> Float[np.ndarray, "K V 3"]:
    """The k principal modes of the bodies' residual about v(x), each scaled to one std (metres).

    Args:
        vertices: (N, V, 3) the training bodies, metres.
        x: (N, D) their standardized features.
        linear, offset: the collapsed map, vertices.ravel() = x @ linear + offset.
        k: how many modes; at most N - 1 are returned (a sample of N bodies
            spans no more), and modes with no variance are dropped.

    Returns:
        (K, V, 3) float32, K <= k, in decreasing order of variance.
    """
    n, v, _ = vertices.shape
    if x.shape[0] != n:
        raise ValueError(f"{n} bodies but {x.shape[0]} feature rows")
    if k < 0:
        raise ValueError(f"k must be >= 0, got {k}")
    # float64: the Gram matrix of N bodies of 3V coordinates sums ~1e5 products per entry.
    r = vertices.reshape(n, -1).astype(np.float64) - (np.asarray(x, np.float64) @ np.asarray(linear, np.float64)
                                                      + np.asarray(offset, np.float64))
    r = r.reshape(n, v, 3)
    r -= r.mean(axis=1, keepdims=True)  # the fit has its own translation
    r = r.reshape(n, -1)
    r -= r.mean(axis=0)
    gram = r @ r.T
    evals, evecs = np.linalg.eigh(gram)
    order = np.argsort(evals)[::-1][: min(k, n - 1)]
    keep = order[evals[order] > 1e-12 * max(float(evals.max()), 1e-300)]
    # U^T R / sqrt(N - 1) = s V^T / sqrt(N - 1): the principal directions, one std long.
    modes = (evecs[:, keep].T @ r) / np.sqrt(max(n - 1, 1))
    return modes.reshape(len(keep), v, 3).astype(np.float32)
