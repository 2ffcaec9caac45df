"""From deformations to vertices: a sparse least-squares solve by conjugate gradient.

Given a target deformation gradient Q_f per facet, the vertices x minimize

    sum_e w_e || x[head_e] - x[tail_e] - Q_{f_e} (t[head_e] - t[tail_e]) ||^2

over a list of "edges" e (t the template): the two edges v2 - v1, v3 - v1 of
every facet (weighted by the facet's template area), so every facet's edges
are the template's deformed by its Q. Deformation gradients say nothing about
where a part that is not connected to the rest sits (Anny's eyes and tongue),
so each vertex of a minor connected component is also tied, with a small
weight, to its nearest vertex of the main body by the Q of a facet there: that
fixes the part's translation and nothing else.

The normal equations L d = r for the displacement d = x - t (L = A^T W A, a
graph Laplacian, the same for x, y and z) are solved matrix-free by a
Jacobi-preconditioned CG (``jax.scipy.sparse.linalg.cg``), many right-hand
sides at once as one (V, k) array. L is singular along translations; the gauge
is fixed by solving (L + 1 1^T / V) d = r, which keeps the template's centroid.

``jax.scipy``'s CG reports no convergence flag, so the true relative residual
is computed and checked: above ``max_residual`` the solve raises
:class:`jaxbody.errors.ConvergenceError` (or, with ``throw=False``, returns it
for the caller). float32 CG stalls near a relative residual of 1e-5;
``float64=True`` (used offline for the collapsed basis) goes further. (lineax's
CG, which does report a result code, returned non-finite values on this (V, k)
block operator when tried with lineax 0.1.1, so the solve stays on
``jax.scipy`` with its own residual check; see ``docs/design.md``.)
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from jaxbody.data.mesh_graph import largest_part
from jaxbody.errors import ConvergenceError
from jaxbody.precision import float64 as float64_solve

__all__ = ["VertexSolver", "make_solver", "right_hand_side", "solve_displacements", "solve_displacements_direct",
           "vertices_from_deformations", "normal_matrix", "MAX_RESIDUAL"]

ATTACHMENT_WEIGHT = 1e-3
# The true relative residual a solve must reach (displacements good to well under 0.01 mm on a body):
# float32 CG stalls near 1e-5, float64 reaches 1e-9 and better.
MAX_RESIDUAL = {False: 1e-4, True: 1e-6}


class VertexSolver(eqx.Module):
    """The fixed part of the solve: template and the weighted edge equations."""

    template: Float[Array, "V 3"]
    heads: Int[Array, " E"]
    tails: Int[Array, " E"]
    facet: Int[Array, " E"]
    vectors: Float[Array, "E 3"]
    weights: Float[Array, " E"]
    diagonal: Float[Array, " V"]
    # L + 1 1^T / V without its rank-one part, as sorted COO rows: a gather and a
    # sorted segment-sum per matvec, much faster on CPU than scatter-adds.
    lap_rows: Int[Array, " nnz"]
    lap_cols: Int[Array, " nnz"]
    lap_vals: Float[Array, " nnz"]

    @property
    def n_vertices(self) -> int:
        return self.template.shape[0]


def make_solver(template: Float[np.ndarray, "V 3"], faces: Int[np.ndarray, "F 3"]) -> VertexSolver:
    """Build the solve for one template mesh (metres) and its triangles."""
    import scipy.sparse as sp  # here, not at the top: offline only, and 0.2 s of every command's start
    from scipy.spatial import cKDTree

    t = np.asarray(template, np.float64)
    f = np.asarray(faces, np.int64)
    n, nf = len(t), len(f)
    area = 0.5 * np.linalg.norm(np.cross(t[f[:, 1]] - t[f[:, 0]], t[f[:, 2]] - t[f[:, 0]]), axis=1)
    w = area / area.mean()
    heads = [f[:, 1], f[:, 2]]
    tails = [f[:, 0], f[:, 0]]
    facet = [np.arange(nf), np.arange(nf)]
    weights = [w, w]

    used = np.zeros(n, bool)
    used[f.ravel()] = True
    main = largest_part(f, n)
    main_vertices = np.flatnonzero(main)
    minor = np.flatnonzero(used & ~main)
    if len(minor):
        nearest = main_vertices[cKDTree(t[main_vertices]).query(t[minor])[1]]
        # A main-body facet at each nearest vertex supplies the Q of the tie.
        facet_of_vertex = np.zeros(n, np.int64)
        main_faces = np.flatnonzero(main[f].all(1))
        facet_of_vertex[f[main_faces].ravel()] = np.repeat(main_faces, 3)
        heads.append(minor)
        tails.append(nearest)
        facet.append(facet_of_vertex[nearest])
        weights.append(np.full(len(minor), ATTACHMENT_WEIGHT))
    heads, tails, facet, weights = (np.concatenate(x) for x in (heads, tails, facet, weights))
    vectors = t[heads] - t[tails]
    diag = np.zeros(n)
    np.add.at(diag, heads, weights)
    np.add.at(diag, tails, weights)
    off = sp.coo_matrix((-weights, (heads, tails)), shape=(n, n))
    lap = (off + off.T + sp.diags(diag)).tocsr()
    lap.sum_duplicates()
    lap.sort_indices()
    rows = np.repeat(np.arange(n), np.diff(lap.indptr))
    return VertexSolver(
        lap_rows=jnp.asarray(rows, jnp.int32),
        lap_cols=jnp.asarray(lap.indices, jnp.int32),
        lap_vals=jnp.asarray(lap.data, jnp.float32),
        template=jnp.asarray(t, jnp.float32),
        heads=jnp.asarray(heads, jnp.int32),
        tails=jnp.asarray(tails, jnp.int32),
        facet=jnp.asarray(facet, jnp.int32),
        vectors=jnp.asarray(vectors, jnp.float32),
        weights=jnp.asarray(weights, jnp.float32),
        diagonal=jnp.asarray(diag + 1.0 / n, jnp.float32),
    )


def _scatter(solver, y, n):
    """A^T: (E, k) edge values -> (V, k)."""
    return jnp.zeros((n, y.shape[-1]), y.dtype).at[solver.heads].add(y).at[solver.tails].add(-y)


def _normal_matvec(solver, d):
    y = jax.ops.segment_sum(
        solver.lap_vals[:, None] * d[solver.lap_cols], solver.lap_rows, num_segments=d.shape[0],
        indices_are_sorted=True,
    )
    return y + jnp.mean(d, axis=0, keepdims=True)


def right_hand_side(solver: VertexSolver, q_minus_identity: Float[Array, "*B F 3 3"]) -> Float[Array, "V 3*B"]:
    """A^T W (b(Q) - A t), the RHS for the displacement; linear in Q - I.

    A batch of deformations (..., F, 3, 3) gives the right-hand sides side by
    side, (V, 3 * batch), ready for one CG solve.
    """
    q = q_minus_identity
    q = q.reshape((-1,) + q.shape[-3:])
    y = jnp.einsum("beij,ej->ebi", q[:, solver.facet], solver.vectors)  # (E, B, 3)
    y = (solver.weights[:, None, None] * y).reshape(y.shape[0], -1)  # (E, B*3)
    rhs = _scatter(solver, y, solver.n_vertices)
    return rhs


def solve_displacements(
    solver: VertexSolver,
    rhs: Float[Array, "V k"],
    *,
    tol: float = 1e-6,
    maxiter: int = 5000,
    float64: bool = False,
    max_residual: float | None = None,
    throw: bool = True,
) -> tuple[Float[Array, "V k"], float]:
    """Solve (L + 1 1^T / V) d = rhs for (V, k) right-hand sides at once.

    Args:
        tol: CG's relative tolerance.
        float64: run the CG in float64 (the offline collapse does; see :mod:`jaxbody.precision`).
        max_residual: the true relative residual ||L d - rhs|| / ||rhs|| the
            answer must reach (default MAX_RESIDUAL for the precision).
        throw: raise :class:`ConvergenceError` when it is not reached; with
            False, return the answer and its residual for the caller to judge.

    Returns:
        (displacements (V, k) float32 JAX array, metres; true relative residual).
    """
    if float64:
        with float64_solve():
            s64 = jax.tree_util.tree_map(lambda a: a.astype(jnp.float64) if a.dtype == jnp.float32 else a, solver)
            d, res = _cg(s64, jnp.asarray(rhs, jnp.float64), jnp.float64(tol), jnp.int32(maxiter))
            d, res = np.asarray(d), float(res)
        d = jnp.asarray(d, jnp.float32)
    else:
        d, res = _cg(solver, jnp.asarray(rhs, jnp.float32), jnp.float32(tol), jnp.int32(maxiter))
        res = float(res)
    limit = MAX_RESIDUAL[float64] if max_residual is None else max_residual
    if throw and not res <= limit:  # `not <=` also catches NaN
        raise ConvergenceError("vertex solve", res, limit, f"{'float64' if float64 else 'float32'} CG, "
                                                           f"{maxiter} iterations at most")
    return d, res


@eqx.filter_jit
def _cg(solver, rhs, tol, maxiter):
    # tol and maxiter arrive as arrays: traced, so a new value does not recompile.
    inv_diag = (1.0 / solver.diagonal)[:, None].astype(rhs.dtype)
    d, _ = jax.scipy.sparse.linalg.cg(
        lambda x: _normal_matvec(solver, x), rhs, M=lambda r: inv_diag * r, tol=tol, maxiter=maxiter
    )
    res = jnp.linalg.norm(_normal_matvec(solver, d) - rhs) / jnp.maximum(jnp.linalg.norm(rhs), 1e-30)
    return d, res


def vertices_from_deformations(
    solver: VertexSolver, q: Float[Array, "F 3 3"], *, tol: float = 1e-6, float64: bool = False, throw: bool = True
) -> tuple[Float[Array, "V 3"], float]:
    """Vertices (V, 3) metres (float32 JAX) whose facets best follow Q, and the true relative residual."""
    rhs = right_hand_side(solver, jnp.asarray(q, jnp.float32) - jnp.eye(3, dtype=jnp.float32))
    d, res = solve_displacements(solver, rhs, tol=tol, float64=float64, throw=throw)
    return solver.template + d, res


def solve_displacements_direct(solver: VertexSolver, rhs: Float[Array, "V k"], *, throw: bool = True
                               ) -> tuple[Float[Array, "V k"], float]:
    """The same solve as :func:`solve_displacements`, by one sparse LU factorization (scipy's SuperLU, float64).

    Many right-hand sides of one system (the offline collapse: 3 (D + 1) per method) are cheaper through one
    factorization and triangular solves than through CG. L is factored with vertex 0 pinned and solved for
    the part of each right-hand side in its range (a right-hand side sums to zero up to rounding: each edge
    adds +1 and -1); the constant part is added back as the CG's gauge does. The true relative residual of
    (L + 1 1^T / V) d = rhs is checked as in the CG path; a singular or failed factorization is a
    ConvergenceError too.
    """
    import scipy.sparse.linalg as spla

    b = np.asarray(rhs, np.float64)
    lap, a = normal_matrix(solver)
    mean_b = b.mean(axis=0)
    try:
        d = spla.splu(lap).solve(b - mean_b)  # the part of b in L's range (rounding leaves b's sum not quite 0)
    except RuntimeError as e:  # SuperLU: "Factor is exactly singular"
        raise ConvergenceError("vertex solve", float("inf"), MAX_RESIDUAL[True], f"sparse LU failed: {e}") from e
    # (L + 1 1^T / V) 1 = 1: the constant part of b moves every vertex alike, as in the CG's gauge.
    d += mean_b - d.mean(axis=0)
    w = np.asarray(solver.weights, np.float64)
    res = float(np.linalg.norm(a.T @ (w[:, None] * (a @ d)) + d.mean(0) - b) / max(np.linalg.norm(b), 1e-30))
    if throw and not res <= MAX_RESIDUAL[True]:
        raise ConvergenceError("vertex solve", res, MAX_RESIDUAL[True], "sparse LU")
    return jnp.asarray(d, jnp.float32), res


def normal_matrix(solver: VertexSolver):
    """scipy.sparse CSC matrix of L + e_0 e_0^T (L with the gauge fixed by pinning vertex 0), and the edge matrix A.

    The direct solve's system, and an independent (sparse LU) oracle for the CG solve in tests.
    """
    import scipy.sparse as sp

    h, t, w = (np.asarray(x) for x in (solver.heads, solver.tails, solver.weights))
    n, e = solver.n_vertices, len(h)
    a = sp.csr_matrix(
        (np.concatenate([np.ones(e), -np.ones(e)]), (np.tile(np.arange(e), 2), np.concatenate([h, t]))), shape=(e, n)
    )
    lap = (a.T @ sp.diags(w.astype(np.float64)) @ a).tolil()
    lap[0, 0] += 1.0
    return lap.tocsc(), a
