"""The closest point of a triangle surface to given points, as barycentric weights on its triangles.

What carries one mesh onto another: a definition's path points onto Anny
(:mod:`jaxbody.measurements.transfer`), SPRING's vertices onto Anny's surface
(:mod:`jaxbody.data.retopology`).
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float, Int

__all__ = ["closest_surface_points", "FACING", "CANDIDATES"]

FACING = 60.0  # degrees: a landing triangle's normal within this of the source normal
CANDIDATES = 8  # nearest vertices whose triangles are searched for the closest surface point


def closest_surface_points(
    points: Float[np.ndarray, "P 3"], vertices: Float[np.ndarray, "V 3"], faces: Int[np.ndarray, "F 3"],
    *, normals: Float[np.ndarray, "P 3"] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The closest point of a triangle surface to each point, as barycentric weights.

    With ``normals`` (the surface normal where each point came from), only
    triangles facing within FACING of it count, where the nearest vertices
    have any; otherwise all do.

    Returns ``(corners (P, 3) int32, weights (P, 3) float64, distance (P,) metres)``:
    point p lands at ``weights[p] @ vertices[corners[p]]``, on triangle
    ``corners[p]``, at ``distance[p]`` from where it was.
    """
    import trimesh
    from scipy.spatial import cKDTree

    points = np.asarray(points, np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must have shape (P, 3), got {points.shape}")
    vertices = np.asarray(vertices, np.float64)
    faces = np.asarray(faces, np.int64)
    used = np.unique(faces)
    # Candidate triangles: those around the nearest vertices. The closest
    # surface point lies on a triangle of one of them unless the triangles are
    # far larger than the gap, which CANDIDATES covers for body meshes.
    _, near = cKDTree(vertices[used]).query(points, k=min(CANDIDATES, len(used)))
    near = used[np.atleast_2d(near.T).T]
    corner = faces.ravel()
    order = np.argsort(corner, kind="stable")
    count = np.bincount(corner, minlength=len(vertices))
    rank = np.arange(len(corner)) - np.repeat(np.cumsum(count) - count, count)
    table = np.full((len(vertices), max(int(count.max()), 1)), -1, np.int64)  # each vertex's faces
    table[corner[order], rank] = order // 3
    cand = table[near].reshape(len(points), -1)  # (P, C) face ids, -1 padding
    safe = np.maximum(cand, 0)
    tri = vertices[faces[safe]]  # (P, C, 3, 3)
    rep = np.broadcast_to(points[:, None], cand.shape + (3,))
    foot = trimesh.triangles.closest_point(tri.reshape(-1, 3, 3), rep.reshape(-1, 3)).reshape(rep.shape)
    dist = np.where(cand >= 0, np.linalg.norm(foot - rep, axis=-1), np.inf)
    if normals is not None:
        fn = np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0])
        fn /= np.maximum(np.linalg.norm(fn, axis=-1, keepdims=True), 1e-30)
        n = np.asarray(normals, np.float64)
        n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-30)
        facing = np.einsum("pcd,pd->pc", fn, n) > np.cos(np.radians(FACING))
        any_facing = (facing & (cand >= 0)).any(1, keepdims=True)
        dist = np.where(facing | ~any_facing, dist, np.inf)
    best = np.argmin(dist, axis=1)
    rows = np.arange(len(points))
    triangle, foot, distance = safe[rows, best], foot[rows, best], dist[rows, best]
    corners = faces[triangle]
    weights = trimesh.triangles.points_to_barycentric(vertices[corners], foot)
    # The foot lies on the triangle, so its weights are in [0, 1]; clip rounding.
    weights = np.clip(weights, 0.0, 1.0)
    weights /= weights.sum(1, keepdims=True)
    return corners.astype(np.int32), weights, np.asarray(distance)
