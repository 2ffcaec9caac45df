"""Scans as the inverse fit receives them: checked, thinned evenly, stood up.

A scan is an (N, 3) array of points in metres, in any placement: a mesh's
vertices or points sampled on its surface, of any topology, with holes and
noise. :func:`check_scan` refuses what cannot be a body scan (with the fix);
:func:`even_subsample` thins it evenly over space; :func:`upright_rotations`
gives the two ways to stand it up.
"""

from __future__ import annotations

import numpy as np

from jaxbody.data.mesh_io import MAX_SCAN_POINTS
from jaxbody.errors import ScanError

__all__ = ["check_scan", "even_subsample", "surface_points", "upright_rotations", "UPRIGHT_ANGLE"]

UPRIGHT_ANGLE = 30.0  # degrees: a scan whose longest axis is this close to z keeps its own vertical


def check_scan(points: np.ndarray) -> None:
    """Reject empty, degenerate and wrongly scaled scans with a message that says how to fix them."""
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ScanError(f"scan points must have shape (N, 3), got {p.shape}")
    if len(p) < 200:
        raise ScanError(f"the scan has {len(p)} points; at least 200 are needed to fit a body")
    if len(p) > MAX_SCAN_POINTS:
        raise ScanError(f"the scan has {len(p)} points, more than {MAX_SCAN_POINTS}: downsample it first (for "
                        "example one point per 5 mm voxel)")
    if not np.isfinite(p).all():
        raise ScanError("the scan has NaN or infinite coordinates")
    extent = float(np.max(p.max(0) - p.min(0)))
    sv = np.linalg.svd(p - p.mean(0), compute_uv=False)
    if sv[2] < 1e-3 * sv[0]:
        raise ScanError("the scan is degenerate (its points lie on a line or a plane): nothing to fit")
    if extent > 3.0:
        for factor, unit in ((1000.0, "millimetres"), (100.0, "centimetres")):
            if 0.5 <= extent / factor <= 3.0:
                raise ScanError(f"the scan is {extent:.0f} units across: it looks like it is in {unit}. jaxbody "
                                f"scans are in metres: scale it by 1/{factor:.0f} (CLI: --scan-units "
                                f"{'mm' if factor == 1000 else 'cm'})")
        raise ScanError(f"the scan is {extent:.1f} m across, too large for a body alone: if it holds a floor, a wall "
                        "or other objects, crop them away first; else check its units (metres)")
    if extent < 0.3:
        raise ScanError(f"the scan is only {extent:.2f} m across: too small for a body (wrong units?)")


def even_subsample(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """About n of the points, spread evenly over the scan: one per cell of a voxel grid.

    Scans and meshes are sampled unevenly (a body mesh has most of its vertices
    on the face and hands); a random subset would give those regions most of
    the fit's weight. The cell size is found by bisection so that about n cells
    are occupied; each keeps one of its points at random.
    """
    if len(points) <= n:
        return points
    order = rng.permutation(len(points))
    p = points[order]
    lo, hi = 1e-4, float(np.max(p.max(0) - p.min(0)))
    for _ in range(30):
        h = np.sqrt(lo * hi)
        cell = np.floor((p - p.min(0)) / h).astype(np.int64)
        span = cell.max(0) + 1
        _, first = np.unique((cell[:, 0] * span[1] + cell[:, 1]) * span[2] + cell[:, 2], return_index=True)
        if len(first) > n:
            lo = h
        else:
            hi = h
        if abs(len(first) - n) <= 0.05 * n:
            break
    return p[np.sort(first)]


def surface_points(vertices: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator,
                   *, return_faces: bool = False):
    """(n, 3) points uniform over a mesh's area (and, with return_faces, the (n,) face of each).

    Raises ScanError for faces that do not index the vertices or span no area.
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise ScanError(f"scan faces must be an (F, 3) integer array, got {f.dtype} {f.shape}")
    if len(f) == 0 or f.min() < 0 or f.max() >= len(v):
        raise ScanError(f"scan faces must index its {len(v)} vertices (0 to {len(v) - 1}); got "
                        f"{'no faces' if len(f) == 0 else f'indices {f.min()} to {f.max()}'}")
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    if not area.sum() > 0:
        raise ScanError("the scan's faces span no area: pass the points alone")
    face = rng.choice(len(f), size=n, p=area / area.sum())
    r1, r2 = rng.uniform(size=(2, n, 1))
    s = np.sqrt(r1)
    pts = (1 - s) * a[face] + s * (1 - r2) * b[face] + s * r2 * c[face]
    return (pts, face) if return_faces else pts


def upright_rotations(points: np.ndarray) -> list[np.ndarray]:
    """Two rotations (3, 3) that may stand the scan up in the model's frame (z up).

    A standing body's longest principal axis is its height, but head and feet
    cannot be told apart from the axis alone: the axis is turned onto z both
    ways and the fit keeps whichever fits better. A scan whose axis is already
    within UPRIGHT_ANGLE of z keeps its own vertical (the principal axis of a
    cropped scan need not be exactly vertical) and is only also tried upside down.
    """
    c = np.asarray(points, np.float64)
    c = c - c.mean(0)
    axis = np.linalg.svd(c, full_matrices=False)[2][0]
    if abs(axis[2]) >= np.cos(np.radians(UPRIGHT_ANGLE)):
        return [np.eye(3), np.diag([1.0, -1.0, -1.0])]  # as given, and turned over about x
    return [_align(sign * axis, np.array([0.0, 0.0, 1.0])) for sign in (1.0, -1.0)]


def _align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation taking unit vector a onto unit vector b, about their common normal (a != -b)."""
    v, cos = np.cross(a, b), float(a @ b)
    k = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + k + k @ k / (1.0 + cos)


