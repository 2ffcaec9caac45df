"""Where the body stands in the scan: the inverse fit's coarse rigid search.

The mean body is moved rigidly onto a thinned copy of the scan from many
starts at once: each way of standing the scan up (:func:`~jaxbody.inverse.scan.upright_rotations`),
n_yaw turns about the vertical, and a few horizontal offsets (a partial
scan's centroid is not the body's: a front-only scan's lies ~10 cm ahead of
it, one side's ~10 cm beside it). All starts are solved together (vmapped
Levenberg-Marquardt on rotation and translation) under a robust kernel that
narrows from 10 to 2 cm, and scored by the robust point-to-plane cost.
:func:`distinct` then keeps the best placements that differ by more than a
quarter turn: a rigid mean body cannot always tell a body's front from its
back, so the fit tries a few with shape before it chooses, and
:func:`placement_margin` says how clearly the best of them won.
"""

from __future__ import annotations

import itertools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from scipy.spatial import cKDTree

from jaxbody.data.mesh_graph import vertex_normals
from jaxbody.deformation.articulation import rotation_matrix
from jaxbody.inverse.residual import POINT_WEIGHT, TILT_PRIOR

__all__ = ["rigid_starts", "distinct", "placement_margin", "OFFSETS", "COARSE_HUBER"]

COARSE_HUBER = (0.1, 0.04, 0.02)  # metres: the robust kernel's widths, one batched solve each
OFFSETS = ((0.0, 0.0), (0.0, -0.1), (0.0, 0.1), (-0.1, 0.0), (0.1, 0.0))  # (x, y) metres, model frame
RIGID_STEPS = 10  # per kernel width

_rotations = jax.jit(jax.vmap(rotation_matrix))


@eqx.filter_jit
def _solve_rigid(w, t, body, points, pairs, normals, weights, max_steps):
    """Levenberg-Marquardt on the pose alone of S starts at once (vmapped); the body is fixed."""
    def one(w, t, points, pairs, normals, weights):
        def residuals(y, _):
            w, t = y
            d = points @ rotation_matrix(w).T + t - body[pairs]
            r = weights * jnp.concatenate([jnp.sum(d * normals, axis=1), POINT_WEIGHT * d.ravel()])
            return jnp.concatenate([r, TILT_PRIOR * w[:2]])

        solver = optx.LevenbergMarquardt(rtol=1e-6, atol=1e-7)
        return optx.least_squares(residuals, solver, (w, t), max_steps=max_steps, throw=False).value

    return jax.vmap(one)(w, t, points, pairs, normals, weights)


def _huber(r, delta):
    return np.sqrt(np.minimum(1.0, delta / np.maximum(r, 1e-12)))


def rigid_starts(mean_v: np.ndarray, faces: np.ndarray, points: np.ndarray, uprights: list, n_yaw: int,
                 size: int) -> list[tuple]:
    """Every start's (cost, w (3,), t (3,), upright (3, 3), scan -> model rotation (3, 3)) after the search.

    mean_v (V, 3) the mean body, points (P, 3) the thinned scan (metres), padded
    with zero-weight points to ``size`` (one compilation for most scans).
    """
    live = np.zeros(size, np.float32)
    live[: len(points)] = 1.0
    padded = np.zeros((size, 3))
    padded[: len(points)] = points
    combos = list(itertools.product(uprights, range(n_yaw), OFFSETS))
    stood = np.stack([padded @ u.T for u, _, _ in combos]).astype(np.float32)  # (S, P, 3)
    w = np.array([[0.0, 0.0, 2 * np.pi * k / n_yaw] for _, k, _ in combos], np.float32)
    r = np.asarray(_rotations(jnp.asarray(w)))
    middle = np.einsum("p,spj->sj", live, stood) / live.sum()  # the scan's centroid (padding left out)
    t = mean_v.mean(0) - np.einsum("sj,sij->si", middle, r) + np.array([[*shift, 0.0] for *_, shift in combos])
    w, t = jnp.asarray(w), jnp.asarray(t, jnp.float32)
    tree, normals = cKDTree(mean_v), vertex_normals(mean_v, faces).astype(np.float32)
    for delta in (*COARSE_HUBER, None):
        q = np.einsum("spj,sij->spi", stood, np.asarray(_rotations(w))) + np.asarray(t)[:, None]
        idx = tree.query(q)[1]
        plane = np.abs(np.sum((q - mean_v[idx]) * normals[idx], axis=2))
        if delta is None:  # scored after the last solve
            break
        wts = _huber(plane, delta) * live
        weights = jnp.asarray(np.concatenate([wts, np.repeat(wts, 3, axis=1)], axis=1), jnp.float32)
        w, t = _solve_rigid(w, t, jnp.asarray(mean_v), jnp.asarray(stood), jnp.asarray(idx),
                            jnp.asarray(normals[idx]), weights, RIGID_STEPS)
    costs = np.sum(live * np.minimum(plane, COARSE_HUBER[-1]) ** 2, axis=1) / live.sum()
    turns = np.asarray(_rotations(w), np.float64)
    w, t = np.asarray(w), np.asarray(t)
    return [(float(cost), w[s], t[s], combo[0], turns[s] @ combo[0]) for s, (cost, combo) in
            enumerate(zip(costs, combos))]


def distinct(starts: list[tuple], k: int) -> list[tuple]:
    """The k lowest-cost starts whose rotations differ pairwise by more than 90 degrees."""
    chosen = []
    for start in sorted(starts, key=lambda s: s[0]):
        if all(np.trace(start[4] @ c[4].T) < 1.0 for c in chosen):  # angle > 90 deg: trace < 1 + 2 cos 90
            chosen.append(start)
        if len(chosen) == k:
            break
    return chosen


def placement_margin(costs, rotations) -> float:
    """How clearly the scan places the body: the lowest cost of a fitted placement turned by more than a quarter
    turn from the best one, over the best's cost (>= 1; 1 a tie).

    costs: (S,) the shortlist's fit costs; rotations: (S, 3, 3) each fit's final scan -> model rotation. Starts
    that settled on the best's placement (within a quarter turn of it) are the same answer, not an alternative,
    and a fit whose cost is not finite (diverged) is no evidence either way. inf: no fitted alternative (every
    start settled on one placement, or only one was tried); NaN: no fit has a finite cost.
    """
    costs = np.asarray(costs, np.float64)
    ok = np.isfinite(costs)
    if not ok.any():
        return float("nan")
    b = int(np.argmin(np.where(ok, costs, np.inf)))
    turned = np.array([np.trace(np.asarray(r) @ np.asarray(rotations[b]).T) < 1.0 for r in rotations])
    other = costs[ok & turned]
    if not len(other):
        return float("inf")
    second, first = float(other.min()), float(costs[b])
    if first <= 0.0:
        return 1.0 if second <= 0.0 else float("inf")
    return max(second / first, 1.0)
