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

import functools

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Float

from jaxbody.measure import MEASUREMENT_NAMES, measure
from jaxbody.model import BodyModel
from jaxbody.reshape import features_of, reshape_vertices

__all__ = ["smooth_basis", "refine", "RefineResult"]

UNITS = np.array([0.1] + [1.0] * (len(MEASUREMENT_NAMES) - 1), np.float32)  # kg, then mm


def smooth_basis(faces: np.ndarray, n_vertices: int, k: int = 24) -> np.ndarray:
    """(V, k) the k lowest-frequency eigenvectors of the mesh's graph Laplacian (orthonormal)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    f = np.asarray(faces)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    adj = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_vertices, n_vertices)).tocsr()
    adj = ((adj + adj.T) > 0).astype(np.float64)
    lap = sp.diags(np.asarray(adj.sum(1)).ravel()) - adj
    # Shift-invert about a small negative value: the smallest eigenpairs, fast and stable.
    _, vecs = spla.eigsh(lap.tocsc(), k=k, sigma=-1e-3, which="LM")
    return vecs.astype(np.float32)


class RefineResult(eqx.Module):
    vertices: Float[Array, "V 3"]
    features: Float[Array, "19"]
    residual_coefficients: Float[Array, "K 3"]
    converged: bool


@functools.lru_cache(maxsize=4)
def _basis_for(faces_bytes: bytes, n_faces: int, n_vertices: int, k: int):
    faces = np.frombuffer(faces_bytes, dtype=np.int32).reshape(n_faces, 3)
    return jnp.asarray(smooth_basis(faces, n_vertices, k))


def refine(
    model: BodyModel,
    target: Float[np.ndarray, "19"],
    *,
    method: str = "rfe",
    k: int = 24,
    feature_damping: float = 0.05,
    residual_damping: float = 0.5,
    max_steps: int = 50,
) -> RefineResult:
    """Refine the body of `target` (19 measurements, mm and kg) until its measurements match them.

    Starts from the method's body for `target`; returns the refined vertices (metres).
    """
    faces = np.ascontiguousarray(np.asarray(model.faces, np.int32))
    basis = _basis_for(faces.tobytes(), len(faces), model.n_vertices, k)
    target = jnp.asarray(target, jnp.float32)
    x0 = features_of(model, target)
    sol = _solve(model, basis, target, x0, method, feature_damping, residual_damping, max_steps)
    x, c = sol.value
    vertices = reshape_vertices(model, x, method) + basis @ c
    return RefineResult(vertices, x, c, bool(sol.result == optx.RESULTS.successful))


@eqx.filter_jit
def _solve(model, basis, target, x0, method, a, b, max_steps):
    units = jnp.asarray(UNITS)

    def residuals(params, _):
        x, c = params
        v = reshape_vertices(model, x, method) + basis @ c
        r = (measure(model.definition, v) - target) / units
        return jnp.concatenate([r, a * (x - x0), b * c.ravel() * 1000.0])

    y0 = (x0, jnp.zeros((basis.shape[1], 3), jnp.float32))
    solver = optx.LevenbergMarquardt(rtol=1e-6, atol=1e-4)
    return optx.least_squares(residuals, solver, y0, max_steps=max_steps, throw=False)
