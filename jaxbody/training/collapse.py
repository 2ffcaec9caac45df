"""Collapsing an affine deformation model into a vertex basis (offline).

A method's facets follow Q(x) = Q0 + x W, and the vertex solve is linear in
Q - I, so the vertices are affine in x too: one solve per feature column and
one for the constant part give the (V, 3, D + 1) basis B with which the online
stage builds a body by one matrix product (:mod:`jaxbody.online.maps`). All
3 (D + 1) right-hand sides go through one sparse LU factorization of the
vertex system (float64; the float64 CG gives the same basis, see the tests,
at many times the cost).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxbody.deformation.vertex_solve import (
    make_solver,
    right_hand_side,
    solve_displacements,
    solve_displacements_direct,
)
from jaxbody.model.maps import MethodMaps

__all__ = ["collapse", "build_methods"]


def collapse(solver, w: np.ndarray, q0: np.ndarray, *, direct: bool = True, tol: float = 1e-9,
             maxiter: int = 5000) -> np.ndarray:
    """The (V, 3, D + 1) float32 vertex basis of the affine model (W (F, D, 9), Q0 (F, 9)).

    Column j < D is the displacement caused by feature j (deformation W_j,
    linear part); column D the displacement of the constant part Q0 - I.

    direct: one sparse LU factorization (default); False: the float64 CG (tol, maxiter).

    Raises:
        ConvergenceError: the solve did not reach its residual.
    """
    f, d, _ = w.shape
    q = np.concatenate([np.transpose(w, (1, 0, 2)), (q0 - np.eye(3).reshape(1, 9))[None]], axis=0)
    rhs = right_hand_side(solver, jnp.asarray(q.reshape(d + 1, f, 3, 3), jnp.float32))
    if direct:
        disp, _ = solve_displacements_direct(solver, rhs)
    else:
        disp, _ = solve_displacements(solver, rhs, tol=tol, maxiter=maxiter, float64=True)
    return np.asarray(disp).reshape(-1, d + 1, 3).transpose(0, 2, 1).astype(np.float32)


def build_methods(template: np.ndarray, faces: np.ndarray, fits: dict[str, tuple[np.ndarray, np.ndarray]]) -> dict:
    """{method: MethodMaps} from {method: (W, Q0)}, each collapsed on the template's vertex solve."""
    solver = make_solver(template, faces)
    return {name: MethodMaps.of(w, q0, collapse(solver, w, q0), template) for name, (w, q0) in fits.items()}
