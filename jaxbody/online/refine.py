"""Measurement-exact refinement (beyond the paper), solved with Optimistix.

The RFE-local body matches its input measurements only approximately (its
maps are least-squares fits). Refinement moves the body within the model's
learned space (the 19 standardized features x) plus a small smooth residual
(the K smoothest vibration modes of the mesh, per coordinate) until the mesh's
own measurements match the requested ones:

    min_{x, c}  sum_m ((measure(v(x, c))_m - target_m) / unit_m)^2
                + a^2 ||x - x0||^2 + b^2 ||c||^2,      v = reshape(x) + S c

with Levenberg-Marquardt. unit is 1 mm for lengths and 0.1 kg for weight; the
small damping terms a, b keep the solution near the model's body.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Float

from jaxbody.errors import ConvergenceError
from jaxbody.measurements.measure import measure
from jaxbody.measurements.names import MEASUREMENT_NAMES
from jaxbody.model.body_model import BodyModel
from jaxbody.model.maps import DEFAULT_METHOD
from jaxbody.online.maps import features_of, reshape_vertices

__all__ = ["refine", "RefineResult"]

UNITS = np.array([0.1] + [1.0] * (len(MEASUREMENT_NAMES) - 1), np.float32)  # kg, then mm
RTOL, ATOL = 1e-6, 1e-4  # Levenberg-Marquardt's own convergence test (Optimistix's Cauchy criterion)


class RefineResult(eqx.Module):
    """The refined body (metres), its features and smooth-residual coefficients, and how the solve ended."""

    vertices: Float[Array, "V 3"]
    features: Float[Array, "19"]
    residual_coefficients: Float[Array, "K 3"]
    converged: bool
    residual: float  # largest |measured - target| on the refined body, in UNITS (0.1 kg, 1 mm)


def refine(
    model: BodyModel,
    target: Float[np.ndarray, "19"],
    *,
    method: str = DEFAULT_METHOD,
    k: int = 24,
    feature_damping: float = 0.05,
    residual_damping: float = 0.5,
    max_steps: int = 50,
    throw: bool = True,
) -> RefineResult:
    """Refine the body of `target` (19 measurements, mm and kg) until its measurements match them.

    Starts from the method's body for `target`; returns the refined vertices (metres).

    Raises:
        ConvergenceError: (with throw=True) Levenberg-Marquardt did not report success;
            with throw=False the result's ``converged`` says so instead.
    """
    if not 1 <= k <= model.smooth_modes.shape[1]:
        raise ValueError(f"k must be from 1 to the model's {model.smooth_modes.shape[1]} smooth modes, got {k}")
    basis = model.smooth_modes[:, :k]
    target = jnp.asarray(target, jnp.float32)
    x0 = features_of(model, target)
    # The dampings as arrays: traced, so other values reuse the compiled solve.
    sol = _solve(model, basis, target, x0, method, jnp.float32(feature_damping), jnp.float32(residual_damping),
                 max_steps)
    x, c = sol.value
    vertices = reshape_vertices(model, x, method) + basis @ c
    miss = float(jnp.max(jnp.abs((measure(model.definition, vertices) - target) / jnp.asarray(UNITS))))
    converged = bool(sol.result == optx.RESULTS.successful)
    if throw and not converged:
        raise ConvergenceError("refine", miss, None, f"Levenberg-Marquardt did not meet its own test (rtol {RTOL:g}, "
                                                     f"atol {ATOL:g} on its steps) in {max_steps} steps; the residual "
                                                     "is the largest miss in units of 1 mm / 0.1 kg")
    return RefineResult(vertices, x, c, converged, miss)


@eqx.filter_jit
def _solve(model, basis, target, x0, method, a, b, max_steps):
    units = jnp.asarray(UNITS)

    def residuals(params, _):
        x, c = params
        v = reshape_vertices(model, x, method) + basis @ c
        r = (measure(model.definition, v) - target) / units
        return jnp.concatenate([r, a * (x - x0), b * c.ravel() * 1000.0])

    y0 = (x0, jnp.zeros((basis.shape[1], 3), jnp.float32))
    solver = optx.LevenbergMarquardt(rtol=RTOL, atol=ATOL)
    return optx.least_squares(residuals, solver, y0, max_steps=max_steps, throw=False)
