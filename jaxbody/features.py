"""Measurements <-> model features: a fixed per-feature transform, then standardization.

Weight grows with the cube of a body's linear size, so the feature for weight
is its cube root; the other 18 (lengths, mm) are used as they are. Features are
then standardized with the training population's mean and std, and every
trained method is affine in these standardized features.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxbody.measure import MEASUREMENT_NAMES

__all__ = ["transform", "inverse_transform", "standardize", "WEIGHT"]

WEIGHT = MEASUREMENT_NAMES.index("weight")


def transform(measurements):
    """(..., 19) measurements (mm, kg) -> (..., 19) raw features (weight -> cube root)."""
    xp = jnp if not isinstance(measurements, np.ndarray) else np
    m = xp.asarray(measurements)
    return m.at[..., WEIGHT].set(xp.cbrt(m[..., WEIGHT])) if xp is jnp else _np_set(m, np.cbrt(m[..., WEIGHT]))


def _np_set(m, w):
    out = np.array(m, dtype=np.float64, copy=True)
    out[..., WEIGHT] = w
    return out


def inverse_transform(features):
    xp = jnp if not isinstance(features, np.ndarray) else np
    f = xp.asarray(features)
    return f.at[..., WEIGHT].set(f[..., WEIGHT] ** 3) if xp is jnp else _np_set(f, f[..., WEIGHT] ** 3)


def standardize(raw, mean, std):
    return (raw - mean) / std
