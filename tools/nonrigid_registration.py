"""Tightening a registration: Anny's surface laid onto another mesh by a smooth non-rigid displacement.

Used by ``tools/derive_anny_definition.py``. ``fit_scan`` leaves Anny's body
7 mm (RMS) from the release's mean mesh: the model cannot take that shape, and
its conform step moves vertices only along their normals, against a strong
smoothness prior meant for noisy scans. A control point carried to the closest
point of a surface 7 mm away, 20 mm in the crotch, lands on the wrong side of a
fold (the rise came out 100 mm long). A clean mesh needs no such prior.

Non-rigid ICP (as in Amberg et al., CVPR 2007, with a bending term instead of
their affine stiffness): rounds of

    min_d  sum_j w_j |v_j + d_j - t_j|^2 + sum_i u_i |v_(a_i) + d_(a_i) - p_i|^2 + lam |L d|^2

with t_j the point-to-plane foot of Anny vertex j on the target (closest of
dense surface samples, moved along the sample's face normal), p_i target
samples pulled to their closest Anny vertex a_i (so folds Anny lacks still get
surface), w and u zero for pairs farther than ``reach`` or facing away, L the
graph Laplacian of Anny's main surface. lam falls each round, so the body
first moves as a whole and then settles onto the surface. Float64 throughout:
lam |L|^2 is stiff next to the data terms (sparse LU of scipy, a tool-time
solve, not the library's).
"""

from __future__ import annotations

import numpy as np

STIFFNESS = (30.0, 10.0, 3.0, 1.0, 0.3, 0.1)  # lam by round, in units of one pair's weight
REACH = (0.04, 0.03, 0.02, 0.015, 0.01, 0.01)  # metres: pairs farther apart are not the same place
FACING = 0.3  # cosine: pairs whose normals disagree more are two sides of a fold


def _laplacian(faces, n):
    import scipy.sparse as sp

    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    a = sp.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n)).tocsr()
    a.data[:] = 1.0
    deg = np.asarray(a.sum(1)).ravel()
    inv = np.where(deg > 0, 1.0 / np.maximum(deg, 1), 0.0)
    return sp.identity(n) - sp.diags(inv) @ a


def tighten(vertices, faces, target_vertices, target_faces, *, samples=200_000, seed=0):
    """Anny's ``vertices`` (V, 3, metres) moved smoothly onto the target surface; returns (vertices, rms_mm).

    Only vertices of ``faces`` (Anny's main surface) take data terms and
    edges; the rest (eyes, tongue) stay where they were. ``rms_mm`` is the RMS distance of
    20000 of the target's samples to the moved surface (millimetres).
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla
    import trimesh
    from scipy.spatial import cKDTree

    from jaxbody.data.mesh_graph import vertex_normals
    from jaxbody.data.surface import closest_surface_points

    v = np.asarray(vertices, np.float64).copy()
    f = np.asarray(faces, np.int64)
    target = trimesh.Trimesh(np.asarray(target_vertices, np.float64), np.asarray(target_faces), process=False)
    pts, fid = trimesh.sample.sample_surface(target, samples, seed=seed)
    pn = np.asarray(target.face_normals)[fid]
    tree = cKDTree(pts)
    n = len(v)
    on = np.zeros(n, bool)
    on[f.ravel()] = True
    lap = _laplacian(f, n)
    bending = (lap.T @ lap).tocsc()
    for lam, reach in zip(STIFFNESS, REACH):
        vn = vertex_normals(v, f)
        # Anny vertex -> target surface (point to plane through the nearest sample).
        dist, k = tree.query(v)
        foot = v - ((v - pts[k]) * pn[k]).sum(1, keepdims=True) * pn[k]
        w = (on & (dist < reach) & ((vn * pn[k]).sum(1) > FACING)).astype(np.float64)
        # Target sample -> nearest Anny vertex of the main surface.
        main = np.flatnonzero(on)
        d2, a = cKDTree(v[main]).query(pts)
        a = main[a]
        u = ((d2 < reach) & ((vn[a] * pn).sum(1) > FACING)).astype(np.float64)
        u *= len(main) / len(pts)  # the two directions weigh alike
        wa = np.bincount(a, weights=u, minlength=n)
        rhs_a = np.stack([np.bincount(a, weights=u * (pts[:, c] - v[a, c]), minlength=n) for c in range(3)], 1)
        system = (sp.diags(w + wa) + lam * bending).tocsc()
        solve = spla.splu(system + sp.identity(n, format="csc") * 1e-9)
        rhs = w[:, None] * (foot - v) + rhs_a
        v = v + np.stack([solve.solve(rhs[:, c]) for c in range(3)], 1)
    check = np.random.default_rng(seed).choice(len(pts), min(20_000, len(pts)), replace=False)
    _, _, gap = closest_surface_points(pts[check], v, f)
    return v, float(np.sqrt(np.mean(gap ** 2)) * 1000)
