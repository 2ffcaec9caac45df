"""Simulated scans of a known body, of every kind a user brings, for the inverse mode's evaluation.

A body (vertices in metres, Z up, facing -y, as the models' bodies stand) is
scanned as points sampled evenly over its surface (as a scanner samples it),
or as a depth camera sees it, then cropped:

- ``whole``; ``back half removed`` (the points behind the median depth, half
  the surface by area); ``arms removed`` (the faces of both arms, from the
  model's arm shares); ``head and feet removed`` (above the chin, below the
  ankles: a booth that misses the top of the head and the floor);
- ``single view``: what one depth camera at a random height and azimuth sees,
  self-occlusion included (a z-buffer over a dense surface sample, one point
  per pixel); ``two views``: two such cameras, front and back;
- ``small share``: the cap of the surface beyond a vertical plane of random
  azimuth that keeps SMALL_SHARE of its area (a hand-held scan of one side of
  a standing person, head to feet);
  ``small share, mesh``: the same cut of the body's own mesh, faces kept, as a
  partial mesh file holds it (its vertices crowd where the mesh is fine).

Every scan is then moved (a random turn about the vertical, a random shift)
and given Gaussian noise. :func:`scan_body` returns the points, the faces
(only for a mesh scan) and the rigid motion, so the truth can be moved with it.
"""

from __future__ import annotations

import numpy as np

from jaxbody.data.mesh_graph import face_areas
from jaxbody.inverse.scan import surface_points

__all__ = ["KINDS", "scan_body", "sample_surface", "depth_view", "SMALL_SHARE"]

KINDS = ("whole", "back half removed", "single view", "two views", "arms removed", "head and feet removed",
         "small share", "small share, mesh")
SMALL_SHARE = 0.125  # of the surface area kept by the small-share cut
CHIN, ANKLE = 0.87, 0.045  # of the standing height: above and below are cut by "head and feet removed"
CAMERA_DISTANCE = 2.5  # metres from the body's vertical axis
CAMERA_HEIGHTS = (0.6, 1.8)  # metres above the feet, drawn uniformly
PIXEL = 0.004  # metres of surface per depth pixel at the body (a 640 x 480 sensor at ~2.5 m)


def sample_surface(v: np.ndarray, f: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) points uniform over the mesh's area and the (n,) face each lies on."""
    return surface_points(v, f, n, rng, return_faces=True)


def depth_view(v: np.ndarray, f: np.ndarray, camera: np.ndarray, rng: np.random.Generator,
               density: int = 400_000) -> np.ndarray:
    """The surface points a pinhole depth camera at ``camera`` (metres), aimed at the body's centre, sees.

    A z-buffer over a dense surface sample: each sample is projected to a pixel
    (PIXEL metres wide at the body's distance) and each pixel keeps its
    nearest sample if that faces the camera (the sample is several times denser
    than the pixels), so the body hides its own far side (an arm in front of
    the torso hides the torso behind it).
    """
    pts, face = sample_surface(v, f, density, rng)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    normal = np.cross(b - a, c - a)[face]
    centre = v.mean(0)
    forward = centre - camera
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = pts - camera
    depth = rel @ forward
    focal = np.linalg.norm(centre - camera) / PIXEL
    px = np.floor(focal * (rel @ right) / depth).astype(np.int64)
    py = np.floor(focal * (rel @ up) / depth).astype(np.int64)
    facing = np.einsum("ij,ij->i", normal, rel) < 0
    key = (px - px.min()) * (py.max() - py.min() + 1) + (py - py.min())
    order = np.lexsort((depth, key))
    first = np.ones(len(order), bool)
    first[1:] = key[order][1:] != key[order][:-1]
    visible = np.zeros(len(pts), bool)
    visible[order] = first & facing[order]
    return pts[visible]


def _camera(v: np.ndarray, azimuth: float, height: float) -> np.ndarray:
    centre = v.mean(0)
    # The body faces -y: azimuth 0 looks at its front.
    return np.array([centre[0] + CAMERA_DISTANCE * np.sin(azimuth), centre[1] - CAMERA_DISTANCE * np.cos(azimuth),
                     v[:, 2].min() + height])


def _cut(points: np.ndarray, v: np.ndarray, kind: str, arm_face: np.ndarray, face: np.ndarray,
         direction: np.ndarray) -> np.ndarray:
    """(N,) bool: which of the evenly sampled points (on faces ``face``) the crop keeps."""
    z = points[:, 2] - v[:, 2].min()
    height = v[:, 2].max() - v[:, 2].min()
    if kind == "back half removed":
        return points[:, 1] < np.median(points[:, 1])
    if kind == "arms removed":
        return ~arm_face[face]
    if kind == "head and feet removed":
        return (z < CHIN * height) & (z > ANKLE * height)
    if kind == "small share":
        d = points @ direction
        return d >= np.quantile(d, 1 - SMALL_SHARE)
    return np.ones(len(points), bool)


def scan_body(v: np.ndarray, f: np.ndarray, kind: str, rng: np.random.Generator, *, arm_shares: np.ndarray,
              n: int = 30000, noise_mm: float = 2.0) -> dict:
    """A simulated scan of the body (V, 3) metres with faces (F, 3); see the module docstring.

    Returns a dict: ``points`` (N, 3) metres, moved and noisy; ``faces`` (M, 3)
    into them for ``small share, mesh`` (else None); ``rotation`` (3, 3) and
    ``translation`` (3,) with points = R body + t before the noise; ``share``,
    the fraction of the body's surface area the scan covers (by its samples).
    """
    if kind not in KINDS:
        raise ValueError(f"unknown scan kind {kind!r}; choose one of {', '.join(KINDS)}")
    v = np.asarray(v, np.float64)
    f = np.asarray(f, np.int64)
    arm_face = np.asarray(arm_shares).max(0)[f].mean(1) > 0.5
    azimuth = rng.uniform(0, 2 * np.pi)
    direction = np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
    faces = None
    if kind in ("single view", "two views"):
        azimuth, height = rng.uniform(0, 2 * np.pi), rng.uniform(*CAMERA_HEIGHTS)
        views = [azimuth] if kind == "single view" else [azimuth, azimuth + np.pi]
        pts = np.concatenate([depth_view(v, f, _camera(v, a, height), rng) for a in views])
        if len(pts) > n:
            pts = pts[rng.choice(len(pts), n, replace=False)]
        dense, _ = sample_surface(v, f, 100_000, rng)
        share = _covered(dense, pts)
    elif kind == "small share, mesh":
        centroid = (v[f].mean(1) @ direction)
        keep = centroid >= np.quantile(sample_surface(v, f, 100_000, rng)[0] @ direction, 1 - SMALL_SHARE)
        used = np.unique(f[keep])
        remap = np.full(len(v), -1)
        remap[used] = np.arange(len(used))
        pts, faces = v[used], remap[f[keep]]
        area = face_areas(v, f)
        share = float(area[keep].sum() / area.sum())
    else:
        pts, face = sample_surface(v, f, n, rng)
        keep = _cut(pts, v, kind, arm_face, face, direction)
        pts, share = pts[keep], float(keep.mean())
    a = rng.uniform(0, 2 * np.pi)
    rot = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    t = rng.normal(size=3) * 0.5
    pts = pts @ rot.T + t + rng.normal(size=pts.shape) * noise_mm / 1000
    return {"points": pts, "faces": faces, "rotation": rot, "translation": t, "share": share}


def _covered(dense: np.ndarray, pts: np.ndarray, radius: float = 0.01) -> float:
    from scipy.spatial import cKDTree

    return float(np.mean(cKDTree(pts).query(dense, distance_upper_bound=radius)[0] < radius))
