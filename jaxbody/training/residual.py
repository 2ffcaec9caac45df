"""The population's shape beyond the 19 measurements: principal residual modes.

The collapsed RFE body v(x) = x @ linear + offset carries what the 19
measurements explain. Each training body differs from the body of its own
measurements by a residual (where fat sits, the set of the shoulders, the
shape of a calf), and those residuals are far from arbitrary: a few dozen
principal components hold nearly all of them. Scaled to one population
standard deviation they make a Gaussian shape space,

    v(x, z) = v(x) + z @ modes,        z ~ N(0, I),

that the inverse fit (:mod:`jaxbody.inverse.fit`) searches. Unlike smooth mesh
modes, these move vertices only as bodies do, so a fit to a partial scan
completes the unseen side the way the population does.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

from jaxbody.training.pca import gram_pca

__all__ = ["residual_modes"]


def residual_modes(
    vertices: Float[np.ndarray, "N V 3"],
    x: Float[np.ndarray, "N D"],
    linear: Float[np.ndarray, "D 3*V"],
    offset: Float[np.ndarray, " 3*V"],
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
    # Scores / sqrt(N - 1) are one std: the principal directions scaled to one population std.
    components, _, singular = gram_pca(r, k)
    modes = components * (singular / np.sqrt(max(n - 1, 1)))[:, None]
    return modes.reshape(len(modes), v, 3).astype(np.float32)
