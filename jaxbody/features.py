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

__all__ = ["transform", "standardize", "WEIGHT"]

WEIGHT = MEASUREMENT_NAMES.index("weight")


def transform(measurements):
    """(..., 19) measurements (mm, kg) -> (..., 19) raw features (weight -> cube root).

    numpy in (float64, offline fits) gives numpy out; anything else gives a JAX array.
    """
    if isinstance(measurements, np.ndarray):
        out = np.array(measurements, dtype=np.float64)
        out[..., WEIGHT] = np.cbrt(out[..., WEIGHT])
        return out
    m = jnp.asarray(measurements)
    return m.at[..., WEIGHT].set(jnp.cbrt(m[..., WEIGHT]))


def standardize(raw, mean, std):
    return (raw - mean) / std
