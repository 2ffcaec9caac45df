"""Measurements taken on the scan itself, where it shows their path; the fitted body bridges the rest.

The fitted body cannot take every person's shape (a real scan is not one of
the training bodies), and a millimetre of gap along a girth's loop is 6 mm of
girth. Where the scan shows a measurement's path, the truth is on the scan:
each path point k of the fitted body (position P_k, surface normal n_k) is
moved along its normal onto the scan, by d_k, the median signed distance of
the scan points near it (within NEAR_TANGENT of it across the surface, within
MAX_GAP along the normal, and belonging to this part of the body: their
closest body vertex lies within NEAR_VERTEX of the path point, so the other
thigh or an arm beside the chest is not taken; and agreeing, within MAX_SPREAD,
so that points of two surfaces, a fist beside a wrist, are not), less the same median of the
body's own surface, sampled as densely (so what the estimate reads on a curved
surface, or where a path bridges a hollow, cancels: on a body measured against
itself the change is within a millimetre or two). A path point with fewer
than MIN_POINTS such scan points is not seen: it has d_k = 0, the body's own
surface bridging the hole (the smoothing below joins the two over a few
points, so the bridge does not add a step's length at each end).

The offsets are then smoothed along the path (SMOOTHING rounds of [1, 2, 1] / 4
over each point and its neighbours, a window of about +-2 points; the
scanner's noise would otherwise add zigzag length: 2 mm of noise adds 7 mm to
a body's lengths unsmoothed, 1.4 mm so; the price is a rounded corner, which
bodies do not have: a box's girth measured around a round body comes out
30 mm short, against the body's own 100) and the moved path,
P_k + d_k n_k, is measured as the body's own is. Re-measuring the moved path,
not a first-order change of its length, keeps it right where the body misses
the scan by centimetres and unevenly (an elliptic section around a round body:
within a few millimetres).

Why the release's paths and not the convex hull of the scan's section in the
loop's plane (what a tape spans): the 19 names mean the release's paths
(``body_control_points.txt``), which follow the surface into its hollows; on
the SPRING means the convex hulls of those loops are 15 to 88 mm shorter than
the paths themselves (the chest 55, the maximum hip 65 to 88), so a hull would
measure another quantity than the one the name, the training and the real
people's tables mean.

Height: the scan's own crown and soles, where it shows both, against the
body's (the median vertical gap of the scan points whose closest body vertex
is within NEAR_TANGENT of the body's top or bottom, less the body's own). Weight keeps the body's
volume (the scan's own volume needs a closed surface).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from jaxbody.data.mesh_graph import vertex_normals
from jaxbody.inverse.scan import surface_points
from jaxbody.measurements.names import MEASUREMENT_NAMES

__all__ = ["scan_offsets", "NEAR_TANGENT", "NEAR_VERTEX", "MAX_GAP", "MIN_POINTS", "MAX_SPREAD", "SMOOTHING"]

NEAR_TANGENT = 0.008  # m: a scan point this close to a path point across the surface is at that point
NEAR_VERTEX = 0.02  # m: ... and its closest body vertex this close to the path point, so it is this body part
MAX_GAP = 0.04  # m: along the normal; beyond, it is another part of the body, clutter or an outlier
MIN_POINTS = 3  # scan points a path point needs to be seen
MAX_SPREAD = 0.004  # m: median absolute deviation of their offsets beyond which they are not one surface
SMOOTHING = 8  # rounds along the path (the window's std: 2 points, about 7 mm on Anny's paths)
BODY_SAMPLES = 200000  # of the fitted body's surface, for its own reading of the offsets

_HEIGHT = MEASUREMENT_NAMES.index("height")


def scan_offsets(definition, vertices: np.ndarray, faces: np.ndarray,
                 points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What the scan changes in each measurement of the fitted body, and how much of each it shows.

    Args:
        definition: the body's measurement definition.
        vertices: (V, 3) the fitted body in the scan's pose, metres, the scan's frame.
        faces: (F, 3) its triangles.
        points: (N, 3) the scan, same frame.

    Returns:
        (19,) the change (mm; weight 0 kg) to add to the body's measurements,
        and (19,) the share of each measurement's path the scan shows (0 to 1;
        weight 0: it is the body's).
    """
    v = np.asarray(vertices, np.float64)
    q = np.asarray(points, np.float64)
    which = np.asarray(definition.point_measurement)
    nxt = np.asarray(definition.point_next)
    w = np.asarray(definition.point_weights, np.float64)
    pv = np.asarray(definition.point_vertices)
    path = np.einsum("pk,pkd->pd", w, v[pv])
    normal = np.einsum("pk,pkd->pd", w, vertex_normals(v, np.asarray(faces))[pv])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True) + 1e-12

    tree = cKDTree(v)
    nearest_vertex = v[tree.query(q)[1]]  # (N, 3): which part of the body each scan point is on
    d, seen = _median_offsets(path, normal, q, nearest_vertex)
    own = surface_points(v, np.asarray(faces), BODY_SAMPLES, np.random.default_rng(0))
    own_vertex = v[tree.query(own)[1]]
    d_own, own_seen = _median_offsets(path, normal, own, own_vertex)
    seen = seen * own_seen
    d = (d - d_own) * seen

    d = _smooth_along(d, nxt)
    length = np.linalg.norm(path[nxt] - path, axis=1)
    moved = path + d[:, None] * normal
    change = np.bincount(which, weights=np.linalg.norm(moved[nxt] - moved, axis=1) - length, minlength=19) * 1000.0
    # A point is seen with the segment leaving it; an open path's last point has none, so it counts the one
    # arriving at it.
    span = np.maximum(length, np.bincount(nxt, weights=length, minlength=len(nxt)) * (length == 0))
    total = np.bincount(which, weights=span, minlength=19)
    shown = np.bincount(which, weights=span * seen, minlength=19) / np.maximum(total, 1e-15)
    shown[total == 0] = 0.0

    height, both = _height_change(v, q, nearest_vertex)
    height_own, _ = _height_change(v, own, own_vertex)
    # Taken on the scan only where it shows both the crown and the soles: one end alone says nothing of the height.
    change[_HEIGHT], shown[_HEIGHT] = (height - height_own, 1.0) if both else (0.0, 0.0)
    return change, shown


def _smooth_along(d, nxt):
    """d (P,) smoothed along each path: SMOOTHING rounds of [1, 2, 1] / 4 over a point and its two neighbours."""
    prev = np.arange(len(nxt))
    links = nxt != prev  # a path's end links to itself
    prev[nxt[links]] = np.flatnonzero(links)
    for _ in range(SMOOTHING):
        d = 0.25 * (d[prev] + 2.0 * d + d[nxt])
    return d


def _median_offsets(path, normal, q, nearest_vertex):
    """(P,) median signed offset of the scan along each path point's normal (0 where unseen), and (P,) seen.

    Seen: at least MIN_POINTS scan points, whose offsets agree (their median absolute deviation at most
    MAX_SPREAD: points of two surfaces, a fist beside a wrist or the groin beside a thigh, do not).
    """
    pairs = cKDTree(path).sparse_distance_matrix(cKDTree(q), np.hypot(NEAR_TANGENT, MAX_GAP), output_type="ndarray")
    owner, idx = pairs["i"].astype(np.int64), pairs["j"].astype(np.int64)
    rel = q[idx] - path[owner]
    along = np.einsum("pd,pd->p", rel, normal[owner])
    across = np.linalg.norm(rel - along[:, None] * normal[owner], axis=1)
    own = np.linalg.norm(nearest_vertex[idx] - path[owner], axis=1) < NEAR_VERTEX
    keep = (across < NEAR_TANGENT) & (np.abs(along) < MAX_GAP) & own
    owner, along = owner[keep], along[keep]
    n = np.bincount(owner, minlength=len(path))
    d = _group_median(owner, along, n)
    spread = _group_median(owner, np.abs(along - d[owner]), n)
    seen = (n >= MIN_POINTS) & (spread <= MAX_SPREAD)
    return np.where(seen, d, 0.0), seen.astype(np.float64)


def _group_median(group, values, n):
    """(G,) the median of values in each group (0 for an empty one); n (G,) the group sizes."""
    order = np.lexsort((values, group))
    values = values[order]
    start = np.concatenate([[0], np.cumsum(n)[:-1]])
    lo, hi = start + np.maximum(n - 1, 0) // 2, start + n // 2
    out = np.zeros(len(n))
    some = n > 0
    out[some] = 0.5 * (values[lo[some]] + values[hi[some]])
    return out


def _height_change(v, q, nearest_vertex):
    """(mm, both) the scan's crown over the body's plus its soles below the body's, and whether both are seen."""
    gaps, seen = [], 0
    for end, sign in ((v[:, 2].max(), 1.0), (v[:, 2].min(), -1.0)):
        region = sign * (nearest_vertex[:, 2] - end) > -NEAR_TANGENT  # scan points on the body's top (bottom)
        rise = sign * (q[region, 2] - nearest_vertex[region, 2])
        rise = rise[np.abs(rise) < MAX_GAP]
        if len(rise) >= MIN_POINTS:
            gaps.append(float(np.median(rise)))
            seen += 1
        else:
            gaps.append(0.0)
    return 1000.0 * sum(gaps), seen == 2
