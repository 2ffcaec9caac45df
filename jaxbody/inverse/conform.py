"""Conforming a fitted body to the scan surface: a smooth offset along the normals.

The model body (affine in the 19 features plus a few smooth modes) cannot take
every shape, so a fitted body misses the scan by a few millimetres, and an
offset d of a girth's loop changes that girth by 2 pi d. Measurements of the
scan itself are better taken on the body moved onto the scan surface: each
vertex j moves along its normal n_j by s_j, with s the smooth field

    min_s  sum_i w_i (r_i - sum_k b_ik (m_i . n_k) s_k)^2 + lam s^T L s

over the scan points i: each is projected onto its nearest face of the body
(barycentric coordinates b_ik of the face's corners k, face normal m_i), r_i
is its signed distance along m_i, and w_i is 1 within MAX_OFFSET of the
surface and 0 beyond (other parts of the body, outliers). Pairing points with
faces, not vertices, keeps the estimate unbiased where the body's triangles are
large. L is the mesh's graph Laplacian, which spreads the offset smoothly over
the parts the scan does not see. The normal equations are sparse, symmetric
positive definite, and solved matrix-free by ``jax.scipy``'s conjugate
gradient in float64 (lam L is stiff next to the data term); the true residual
is checked. Moving only along the normals keeps vertices from sliding over the
surface, so the measurement paths stay where the fitted body put them.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Float, Int
from scipy.spatial import cKDTree

from jaxbody.data.mesh_graph import edges as mesh_edges
from jaxbody.data.mesh_graph import largest_part, vertex_normals
from jaxbody.errors import ConvergenceError
from jaxbody.precision import float64

__all__ = ["conform", "MAX_RESIDUAL"]

MAX_OFFSET = 0.01  # metres: farther points are other parts of the body, or outliers
SMOOTHNESS = 4.0  # lam, in units of one scan point's weight
ROUNDS = 1
PAD = 4096
MAX_RESIDUAL = 1e-6  # the true relative residual each float64 CG solve must reach


def _pad(a, size):
    return np.concatenate([a, np.zeros((size - len(a), *a.shape[1:]), a.dtype)])


def _incident_faces(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """(V, K) the faces around each vertex, padded with -1."""
    vf = np.repeat(np.arange(len(faces)), 3)
    order = np.argsort(faces.ravel(), kind="stable")
    vert, fs = faces.ravel()[order], vf[order]
    counts = np.bincount(vert, minlength=n_vertices)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(len(vert)) - start[vert]
    table = np.full((n_vertices, counts.max()), -1, np.int64)
    table[vert, slot] = fs
    return table


def _project(v, faces, incident, tree, ids, points):
    """For each point, a nearby face, barycentric coordinates of its foot on it, and the face normal."""
    _, near = tree.query(points, k=3)
    cand = incident[ids[near]].reshape(len(points), -1)  # (N, 3K), -1 padded
    valid = cand >= 0
    cand = np.where(valid, cand, 0)
    a, b, c = (v[faces[cand, k]] for k in range(3))  # (N, C, 3)
    fn = np.cross(b - a, c - a)
    fn /= np.linalg.norm(fn, axis=2, keepdims=True) + 1e-15
    q = points[:, None, :] - np.einsum("nck,nc->nck", fn, np.einsum("nck,nck->nc", points[:, None, :] - a, fn))
    # Barycentric coordinates of the projection, clamped into the triangle (exact when
    # the projection falls inside, which it does for the nearest face of a dense scan).
    e0, e1, e2 = b - a, c - a, q - a
    d00, d01, d11 = (np.einsum("nck,nck->nc", x, y) for x, y in ((e0, e0), (e0, e1), (e1, e1)))
    d20, d21 = np.einsum("nck,nck->nc", e2, e0), np.einsum("nck,nck->nc", e2, e1)
    den = d00 * d11 - d01 * d01 + 1e-30
    bb, bc = (d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den
    bary = np.clip(np.stack([1 - bb - bc, bb, bc], axis=2), 0.0, None)
    bary /= bary.sum(2, keepdims=True)
    foot = np.einsum("nck,nckx->ncx", bary, np.stack([a, b, c], axis=2))
    dist = np.where(valid, np.linalg.norm(points[:, None, :] - foot, axis=2), np.inf)
    best = dist.argmin(1)
    pick = np.arange(len(points))
    return cand[pick, best], bary[pick, best], fn[pick, best], foot[pick, best]


@functools.partial(jax.jit, static_argnames="n")
def _solve_points(edges, corners, coef, target, weights, lam, maxiter, n):
    """min_s sum_i w_i (target_i - sum_k coef_ik s[corners_ik])^2 + lam s^T L s, by CG on the normal equations."""
    rows = corners.ravel()

    def a(s):
        return jnp.sum(coef * s[corners], axis=1)

    def at(y):
        return jax.ops.segment_sum((coef * y[:, None]).ravel(), rows, n)

    def lap(s):
        diff = s[edges[:, 0]] - s[edges[:, 1]]
        return jax.ops.segment_sum(diff, edges[:, 0], n) - jax.ops.segment_sum(diff, edges[:, 1], n)

    def matvec(s):
        return at(weights * a(s)) + lam * lap(s) + 1e-9 * s

    deg = jax.ops.segment_sum(jnp.ones(2 * edges.shape[0], coef.dtype), edges.T.ravel(), n)
    diag = jax.ops.segment_sum((weights[:, None] * coef**2).ravel(), rows, n) + lam * deg + 1e-9
    rhs = at(weights * target)
    s, _ = jax.scipy.sparse.linalg.cg(matvec, rhs, tol=1e-10, maxiter=maxiter, M=lambda r: r / diag)
    return s, jnp.linalg.norm(matvec(s) - rhs) / (jnp.linalg.norm(rhs) + 1e-30)


def conform(
    vertices: Float[np.ndarray, "V 3"],
    faces: Int[np.ndarray, "F 3"],
    points: Float[np.ndarray, "N 3"],
    *,
    active: np.ndarray | None = None,
    smoothness: float | None = None,
    maxiter: int = 5000,
    pad_to: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Move the body (metres) onto the scan points (metres, same frame) along its normals.

    ``active`` (V,) bool marks the vertices whose faces the scan points may lie
    on (default: the mesh's largest connected part, so that parts inside the
    body, such as a model's eyes, never pair); the others only follow the
    smooth field. ``pad_to``: the solve is padded with zero-weight points to
    at least this many (one compilation for scans of about that size).
    Returns the moved vertices and the (N,) bool mask of the scan points that
    were used (within MAX_OFFSET of the body's surface).

    Raises:
        ConvergenceError: a CG solve (float64, at most maxiter iterations) did
            not reach MAX_RESIDUAL.
    """
    smoothness = SMOOTHNESS if smoothness is None else float(smoothness)
    v = np.asarray(vertices, np.float64)
    faces = np.asarray(faces, np.int64)
    points = np.asarray(points, np.float64)
    edges = jnp.asarray(mesh_edges(faces, len(v)))
    active = largest_part(faces, len(v)) if active is None else np.asarray(active, bool)
    live = active[faces].all(1)
    incident = _incident_faces(faces[live], len(v))
    incident = np.where(incident >= 0, np.flatnonzero(live)[np.maximum(incident, 0)], -1)
    used = np.zeros(len(points), bool)
    with float64():
        for _ in range(ROUNDS):
            n = vertex_normals(v, faces)
            ids = np.flatnonzero(active)
            face, bary, fn, foot = _project(v, faces, incident, cKDTree(v[ids]), ids, points)
            offset = np.einsum("nk,nk->n", points - foot, fn)
            used = np.abs(offset) < MAX_OFFSET
            corners = faces[face]  # (N, 3)
            coef = bary * np.einsum("nk,nck->nc", fn, n[corners])
            # Padded with zero-weight points to a multiple of PAD: one compilation for most scans.
            size = -(-max(len(points), pad_to) // PAD) * PAD
            s, residual = _solve_points(edges, jnp.asarray(_pad(corners, size)), jnp.asarray(_pad(coef, size)),
                                        jnp.asarray(_pad(offset, size)), jnp.asarray(_pad(used, size), jnp.float64),
                                        jnp.float64(smoothness), jnp.int32(maxiter), len(v))
            if not float(residual) <= MAX_RESIDUAL:
                raise ConvergenceError("conform", float(residual), MAX_RESIDUAL, f"float64 CG, {maxiter} iterations")
            v = v + np.asarray(s)[:, None] * n
    return v, used
