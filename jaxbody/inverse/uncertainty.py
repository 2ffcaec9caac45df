"""How sure the inverse fit is of each measurement: the Gauss-Newton covariance, propagated.

The covariance of the fitted features and residual modes is sigma^2 (J^T J +
prior)^-1 at the fit (J the Jacobian of the point-to-plane residuals, sigma^2
their variance, the prior the fit's own), pushed through the Jacobian of the
19 measurements. It counts the scan's noise given the pairing, not the
model's own mismatch: read it as a lower bound.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxbody.inverse.body import body
from jaxbody.measurements.measure import measure

__all__ = ["measurement_uncertainty"]


def measurement_uncertainty(model, method, x, z, arms, whitening, q, idx, normals, plane, prior_weight):
    """One std per measurement from the Gauss-Newton covariance of (x, z) at the fit (arms held as fitted)."""
    idx, normals, q = jnp.asarray(idx), jnp.asarray(normals, jnp.float32), jnp.asarray(q, jnp.float32)
    theta = jnp.concatenate([jnp.asarray(x, jnp.float32), jnp.asarray(z, jnp.float32)])
    d = len(x)

    def body_of(th):
        return body(model, method, th[:d], th[d:], jnp.asarray(arms, jnp.float32))

    def resid(th):
        return jnp.sum((q - body_of(th)[idx]) * normals, axis=1)

    j = np.asarray(jax.jacfwd(resid)(theta), np.float64)
    dof = max(len(plane) - len(theta), 1)
    sigma2 = float(np.sum(np.asarray(plane, np.float64) ** 2) / dof)
    prior = np.eye(len(theta))
    prior[:d, :d] = whitening.T @ whitening  # the fit's own prior: x^T C^-1 x + ||z||^2
    cov = sigma2 * np.linalg.inv(j.T @ j + prior_weight**2 * prior)
    dm = np.asarray(jax.jacfwd(lambda th: measure(model.definition, body_of(th)))(theta), np.float64)
    return np.sqrt(np.maximum(np.diag(dm @ cov @ dm.T), 0.0))
