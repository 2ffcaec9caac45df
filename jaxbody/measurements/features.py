"""Measurements <-> model features: a fixed per-feature transform, then standardization.

Weight grows with the cube of a body's linear size, so the feature for weight
is its cube root; the other 18 (lengths, mm) are used as they are. Features are
then standardized with the training population's mean and std, and every
trained method is affine in these standardized features.

Both functions take any array (numpy or JAX) and return a float32 JAX array
(the float64 policy of :mod:`jaxbody.precision`); offline fits that want
float64 statistics convert the result.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from jaxbody.measurements.names import WEIGHT

__all__ = ["transform", "standardize"]


def transform(measurements: Float[Array, "*B 19"]) -> Float[Array, "*B 19"]:
    """(..., 19) measurements (mm, kg) -> (..., 19) raw features (weight -> cube root), float32."""
    m = jnp.asarray(measurements, jnp.float32)
    return m.at[..., WEIGHT].set(jnp.cbrt(m[..., WEIGHT]))


def standardize(raw: Float[Array, "*B 19"], mean: Float[Array, "19"], std: Float[Array, "19"]) -> Float[Array, "*B 19"]:
    """(raw - mean) / std, float32."""
    return (jnp.asarray(raw, jnp.float32) - jnp.asarray(mean, jnp.float32)) / jnp.asarray(std, jnp.float32)
