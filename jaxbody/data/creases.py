"""Is a body mesh still smooth? The share of its edges folded into creases.

A shape blend pushed past the range it was modelled for (Anny's weight slider
extrapolated beyond its heaviest target) stays smooth for a while and then
crumples: neighbouring triangles fold against each other (the skin of the
chest and knees buckles). A fold shows as an edge whose dihedral angle (the
angle between its two faces' normals) is much sharper than on a reference
body of the same topology. The crease score of a body is the share of its
interior edges whose dihedral angle exceeds the reference's by more than
CREASE_ANGLE degrees, per 10 000 edges. Anny's own women, every slider and
local change inside Anny's range, score at most about 20 (the release's 1531
women fitted without extrapolation: 18); its men, whose local changes fold
the skin more, up to about 75 (docs/body_checks.md). CREASE_LIMIT is the score
an extrapolated body may reach, set by looking at rendered heavy women along
the score: at 45 and 60 they read as heavy bodies, at about 80 crease lines
run across the torso, above 100 the skin of the chest and thighs crumples
(docs/heavy_bodies.png shows the furthest extrapolated bodies that passed).
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float, Int

from jaxbody.data.mesh_graph import face_pairs

__all__ = ["crease_scores", "CREASE_ANGLE", "CREASE_LIMIT"]

CREASE_ANGLE = 30.0  # degrees sharper than the reference body: a fold, not a curve
CHUNK = 32  # bodies per evaluation
CREASE_LIMIT = 50.0  # per 10 000 interior edges: below the first visible crease lines (about 80)


def _dihedral(vertices: np.ndarray, faces: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """(..., E) degrees between the normals of each interior edge's two faces."""
    v = np.asarray(vertices, np.float64)
    a, b, c = (v[..., faces[:, k], :] for k in range(3))
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-15)
    cos = (n[..., pairs[:, 0], :] * n[..., pairs[:, 1], :]).sum(-1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def crease_scores(vertices: Float[np.ndarray, "*B V 3"], faces: Int[np.ndarray, "F 3"],
                  reference: Float[np.ndarray, "V 3"], *, angle: float = CREASE_ANGLE) -> Float[np.ndarray, "*B"]:
    """Per body, how many of 10 000 interior edges fold more than ``angle`` degrees sharper than on ``reference``.

    Args:
        vertices: one body (V, 3) or a batch (B, V, 3), metres, on ``faces``.
        faces: (F, 3) triangles shared by the bodies and the reference.
        reference: (V, 3) a smooth body of the same topology (Anny's mean body of the sex).
        angle: degrees.
    Returns:
        () or (B,) scores; compare with CREASE_LIMIT.
    """
    vertices, reference = np.asarray(vertices), np.asarray(reference)
    if vertices.shape[-2:] != reference.shape or reference.ndim != 2 or reference.shape[1] != 3:
        raise ValueError(f"vertices {vertices.shape} and reference {reference.shape} must share one (V, 3) topology")
    faces = np.asarray(faces)
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise ValueError(f"faces must be a non-empty (F, 3) integer array, got shape {faces.shape}")
    if faces.min() < 0 or faces.max() >= len(reference):
        raise ValueError(f"faces index vertices outside 0..{len(reference) - 1}")
    pairs = face_pairs(faces, len(reference))
    base = _dihedral(reference, faces, pairs)
    flat = vertices.reshape((-1,) + reference.shape)
    # Chunks of bodies keep the (chunk, F, 3) temporaries small for a whole population.
    scores = np.concatenate([((_dihedral(flat[i:i + CHUNK], faces, pairs) - base) > angle).mean(-1) * 1e4
                             for i in range(0, len(flat), CHUNK)])
    return scores.reshape(vertices.shape[:-2])
