"""What a scan from the field holds beside the person: floors, walls and detached things, found and removed.

A scanner's point cloud is rarely the person alone. Two things are removed
before the fit, each for a reason it measures:

- planes: a floor under the feet, a wall behind. RANSAC (PLANE_TRIES planes,
  each through three random points, scored on a subsample) finds the planes
  holding the most points within PLANE_DISTANCE; one is removed when it is
  large and flat as no part of a body is: at least PLANE_SHARE of the points,
  spread at least PLANE_EXTENT in both directions within it, and filling that
  extent (PLANE_FILL of a PLANE_CELL grid: a slab through a body holds as many
  points but only along its section's curves, a quarter of the cells or
  fewer; a single depth view's flattest side fills more but spans less). Up
  to MAX_PLANES are removed, the largest first.
- detached things: pieces of the cloud farther than DETACHED from its largest
  piece (a box or a chair beside the person, a second person standing apart).
  Pieces are those of the graph linking points within DETACHED, on a
  subsample. They matter: the fit thins the scan evenly over space, so a 40 cm
  box beside a person weighs as much as half the body and the placement fails.
  A single view parts a body too (the far hand, seen past the trunk, can lie
  30 to 60 cm from the rest of what the camera sees), and such a piece is
  removed with the rest: the fit then treats that hand as unseen.

Clutter that touches the person (a second person's arm, a little loose
clothing) is not removed here; the fit's robust kernel counts it as outliers.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

__all__ = ["remove_clutter", "Clutter", "PLANE_DISTANCE", "PLANE_SHARE", "PLANE_EXTENT", "PLANE_FILL", "DETACHED"]

PLANE_DISTANCE = 0.012  # m: points this close to a plane are on it (a scanner's noise, a floor's unevenness)
PLANE_SHARE = 0.03  # of the points, at least, on a plane that is removed
PLANE_EXTENT = 0.8  # m: in both directions, at least (a single view's flattest side spans 0.2 to 0.6 m across)
PLANE_TRIES = 300
CANDIDATES = 5  # of the planes holding the most points, tried in turn for a floor or a wall
PLANE_CELL = 0.05  # m: the grid on which a plane's points must fill their extent
PLANE_FILL = 0.6  # of the cells of their extent, at least (a slab through a body fills a quarter)
MAX_PLANES = 3
SCORE_POINTS = 4000  # of the cloud, for scoring planes
DETACHED = 0.2  # m: a piece this far from the largest is another thing (holes at ankles or armpits are smaller)
PIECE_POINTS = 2000  # of the cloud, for finding its pieces


@dataclasses.dataclass(frozen=True)
class Clutter:
    """What was removed from a scan: planes (each (normal, offset), n . p = offset, metres) and point counts."""

    planes: tuple
    on_planes: int
    detached: int


def remove_clutter(points: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, Clutter]:
    """(M, 3) the scan points (N, 3), metres, without floors, walls and detached things, and what was removed."""
    p = np.asarray(points, np.float64)
    keep = np.ones(len(p), bool)
    planes = []
    for _ in range(MAX_PLANES):
        plane = next((c for c in _candidate_planes(p[keep], rng) if _large_and_flat(p, keep, *c)), None)
        if plane is None:
            break
        normal, offset = plane
        planes.append((normal, offset))
        keep &= ~(np.abs(p @ normal - offset) < PLANE_DISTANCE)
    on_planes = int(len(p) - keep.sum())
    rest = np.flatnonzero(keep)[_main_piece(p[keep], rng)]
    return p[rest], Clutter(planes=tuple(planes), on_planes=on_planes, detached=int(keep.sum() - len(rest)))


def _candidate_planes(p, rng):
    """The CANDIDATES RANSAC planes (normal, offset) with the most points within PLANE_DISTANCE, most first."""
    if len(p) < 3:
        return []
    sample = p[rng.choice(len(p), min(SCORE_POINTS, len(p)), replace=False)]
    tri = sample[rng.integers(0, len(sample), (PLANE_TRIES, 3))]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    size = np.linalg.norm(normal, axis=1)
    ok = size > 1e-9
    normal = normal[ok] / size[ok, None]
    offset = np.einsum("td,td->t", normal, tri[ok, 0])
    counts = (np.abs(sample @ normal.T - offset) < PLANE_DISTANCE).sum(0)
    out = []
    for best in np.argsort(-counts)[:CANDIDATES]:
        # Refit on its inliers (least squares), so the plane is the cloud's, not three points'.
        near = sample[np.abs(sample @ normal[best] - offset[best]) < PLANE_DISTANCE]
        centre = near.mean(0)
        n = np.linalg.svd(near - centre, full_matrices=False)[2][2]
        out.append((n, float(n @ centre)))
    return out


def _large_and_flat(p, keep, normal, offset):
    """Whether the points of p (kept) on the plane are a floor or a wall: many, wide, and filling their extent.

    A plane through a body (a slab cutting its surface) holds as many points and spans as far, but only along
    the section's curves: on a PLANE_CELL grid in the plane they fill a quarter of their extent or less; a floor
    or a wall fills it.
    """
    on = p[keep & (np.abs(p @ normal - offset) < PLANE_DISTANCE)]
    if len(on) < PLANE_SHARE * len(p):
        return False
    uv = on @ np.linalg.svd(on - on.mean(0), full_matrices=False)[2][:2].T
    lo, hi = np.percentile(uv, 2, axis=0), np.percentile(uv, 98, axis=0)
    if np.any(hi - lo < PLANE_EXTENT):
        return False
    inside = uv[np.all((uv >= lo) & (uv <= hi), axis=1)]
    cells = len(np.unique(np.floor((inside - lo) / PLANE_CELL).astype(np.int64), axis=0))
    return bool(cells >= PLANE_FILL * np.prod(np.ceil((hi - lo) / PLANE_CELL)))


def _main_piece(p, rng):
    """Indices of the points of the cloud's largest connected piece (all points within DETACHED of it)."""
    if len(p) == 0:
        return np.zeros(0, np.int64)
    sample = p[rng.choice(len(p), min(PIECE_POINTS, len(p)), replace=False)]
    pairs = cKDTree(sample).query_pairs(DETACHED, output_type="ndarray")
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(sample),) * 2)
    _, label = connected_components(graph, directed=False)
    main = sample[label == np.bincount(label).argmax()]
    return np.flatnonzero(cKDTree(main).query(p, distance_upper_bound=DETACHED)[0] < DETACHED)
