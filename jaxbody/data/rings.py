"""Does a body's torso bend as Anny's own bodies of its measurements do? Bands of unusual vertical curvature.

A shape blend pushed to the end of its range can leave a *ring*: a band round
the lower abdomen where the skin's vertical profile kinks in and out over a
row or two of faces. No edge of it folds (the crease score,
:mod:`jaxbody.data.creases`, does not see it) and each vertex alone stays
within what some of Anny's bodies have there (a heavy body's belly fold), so
neither a crease count nor a per-vertex curvature outlier against Anny's whole
population finds it. Two things do:

- the curvature of the vertical profile (the *meridian curvature*: the
  vertical term of each vertex's second fundamental form, fitted to its
  edges' normal curvatures, 1/m), compared with Anny's bodies *of the same
  measurements* (the K_NEAREST of a reference population nearest in the 19
  standardized measurements), so a slim man is judged against slim men;
- a ring runs round the body: the deviations (in robust std of those bodies)
  are averaged along the horizontal edges SMOOTHING times, which keeps a band
  and averages away single vertices.

The ring score of a body is the largest absolute smoothed deviation over the
scored vertices (the torso, less the vertices whose normal is near the
vertical and those with no horizontal neighbour). On the five calibrated men
of ``../shared/pictures/calibrated_men.png`` Anny's closest bodies score
higher with their local changes than without them (four of five at least)
and the corrected bodies well above Anny's own men (tested);
``benchmarks/body_checks.py`` sets the limit on a validation draw of Anny's
own bodies and reports the population and the answered bodies against it
(``docs/body_checks.md``). A body that is itself among the reference bodies
is judged partly against itself. Numpy and scipy, bodies on one topology.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from jaxtyping import Bool, Float, Int

from jaxbody.data.mesh_graph import edges, vertex_normals

__all__ = ["RingReference", "ring_reference", "ring_scores", "meridian_curvature", "K_NEAREST", "SMOOTHING"]

K_NEAREST = 30  # reference bodies a body is judged against (its nearest in the 19 measurements)
SMOOTHING = 6  # rounds of averaging along the horizontal edges: a band survives, a vertex does not
_HORIZONTAL = 0.35  # |cos| to the vertical below which an edge is horizontal
_MAD_SCALE = 1.4826  # a normal distribution's std per median absolute deviation
_MIN_SPREAD = 0.25  # of the median vertex's spread: the least spread a vertex is given
_LEAST_SPREAD = 0.01  # 1/m (a 100 m radius): the least spread at all, where the reference bodies agree exactly
_MAX_NORMAL_Z = 0.9  # |n_z| above which a vertex's tangent plane has no vertical direction to speak of
_MIN_CONDITION = 0.02  # the least eigenvalue ratio of a vertex's edge fit: three distinct directions


@dataclass(frozen=True)
class RingReference:
    """What a ring score compares with (:func:`ring_reference`).

    faces: (F, 3) the topology; scored: (S,) the indices of the vertices scored (see :func:`ring_reference`);
    edges: (E, 2) the mesh's edges;
    horizontal: (S, S) the averaging along horizontal edges (scipy CSR, rows sum to one); curvatures: (N, S) the
    reference bodies' meridian curvatures (1/m); measurements: (N, 19) theirs (mm, kg); scale: (19,) their std.
    """

    faces: np.ndarray
    scored: np.ndarray
    edges: np.ndarray
    horizontal: object
    curvatures: np.ndarray
    measurements: np.ndarray
    scale: np.ndarray


def _edges(template, faces):
    """The mesh's edges, and those horizontal on the template."""
    e = edges(faces, len(template))
    d = template[e[:, 1]] - template[e[:, 0]]
    cos = d[:, 2] / np.maximum(np.linalg.norm(d, axis=1), 1e-12)
    return e, e[np.abs(cos) < _HORIZONTAL]


def _frame_basis(body, normal, tail, head):
    """Per directed edge, its direction's (c^2, s^2, 2 c s) in its tail's frame (vertical projection, across)."""
    vertical = np.array([0.0, 0.0, 1.0]) - normal[:, 2:] * normal  # the vertical's projection on the tangent plane
    vertical /= np.maximum(np.linalg.norm(vertical, axis=1, keepdims=True), 1e-12)
    across = np.cross(normal, vertical)
    d = body[head] - body[tail]
    x, y = (d * vertical[tail]).sum(1), (d * across[tail]).sum(1)
    r2 = np.maximum(x * x + y * y, 1e-18)
    return np.stack([x * x / r2, y * y / r2, 2 * x * y / r2], 1), d


def _gram(basis, tail, n_v):
    return np.stack([np.bincount(tail, basis[:, j] * basis[:, k], n_v) for j in range(3) for k in range(3)],
                    1).reshape(n_v, 3, 3)


def _conditioning(template, normal, e):
    """Per vertex, the smallest over the largest eigenvalue of its edges' fit on the template (0: degenerate)."""
    tail, head = np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]]
    basis, _ = _frame_basis(template, normal, tail, head)
    eig = np.linalg.eigvalsh(_gram(basis, tail, len(template)))
    return eig[:, 0] / np.maximum(eig[:, -1], 1e-18)


def ring_reference(bodies: Float[np.ndarray, "N V 3"], measurements: Float[np.ndarray, "N 19"],
                   faces: Int[np.ndarray, "F 3"], template: Float[np.ndarray, "V 3"],
                   scored: Bool[np.ndarray, " V"]) -> RingReference:
    """A :class:`RingReference` from Anny's own ``bodies`` (at least 2 K_NEAREST of them) and their measurements.

    ``template`` (a body of the topology, upright) says which neighbours lie above, below and beside each
    vertex; ``scored`` which vertices to score (the torso).
    """
    import scipy.sparse as sp

    bodies, faces, template = np.asarray(bodies), np.asarray(faces), np.asarray(template, np.float64)
    measurements, scored = np.asarray(measurements, np.float64), np.asarray(scored, bool)
    if bodies.ndim != 3 or len(bodies) < 2 * K_NEAREST:
        raise ValueError(f"a reference needs (N, V, 3) bodies with N >= {2 * K_NEAREST}, got shape {bodies.shape}")
    if measurements.shape != (len(bodies), 19):
        raise ValueError(f"measurements must be ({len(bodies)}, 19), got {measurements.shape}")
    if template.shape != bodies.shape[1:] or scored.shape != (len(template),):
        raise ValueError(f"template {template.shape} and scored {scored.shape} must match the bodies' (V, 3)")
    if not (np.all(np.isfinite(bodies)) and np.all(np.isfinite(measurements)) and np.all(np.isfinite(template))):
        raise ValueError("bodies, measurements and template must be finite")
    e, flat = _edges(template, faces)
    # Scored: a vertex whose normal is not near the vertical (where the vertical has no direction in the tangent
    # plane, its frame would swing), whose edges span the form's three terms (a well-conditioned fit on the
    # template) and with a horizontal neighbour to average along.
    normal = vertex_normals(template, faces)
    conditioned = _conditioning(template, normal, e) > _MIN_CONDITION
    candidate = scored & (np.abs(normal[:, 2]) < _MAX_NORMAL_Z) & conditioned
    ends = np.zeros(len(template), int)
    both = candidate[flat[:, 0]] & candidate[flat[:, 1]]
    np.add.at(ends, flat[both].ravel(), 1)
    keep = np.nonzero(candidate & (ends > 0))[0]
    if len(keep) == 0:
        raise ValueError("no scored vertex has a tangent vertical, three edge directions and a horizontal neighbour")
    where = np.full(len(template), -1)
    where[keep] = np.arange(len(keep))
    a, b = where[flat[:, 0]], where[flat[:, 1]]
    inside = (a >= 0) & (b >= 0)
    n = len(keep)
    adjacency = sp.coo_matrix((np.ones(2 * inside.sum()), (np.r_[a[inside], b[inside]], np.r_[b[inside], a[inside]])),
                              shape=(n, n)).tocsr() + sp.eye(n, format="csr")
    horizontal = sp.diags(1.0 / np.asarray(adjacency.sum(1)).ravel()) @ adjacency
    shape = RingReference(faces, keep, e, horizontal.tocsr(), np.zeros((0, n), np.float32),
                          measurements, np.maximum(measurements.std(0), 1e-9))
    return dataclasses.replace(shape, curvatures=meridian_curvature(bodies, shape).astype(np.float32))


def meridian_curvature(vertices: Float[np.ndarray, "*B V 3"], reference: RingReference) -> Float[np.ndarray, "*B S"]:
    """Per scored vertex, the curvature of the body's vertical profile there (1/m; positive where it bulges out,
    1/R on a sphere away from its poles, 0 along an upright cylinder's side).

    Each edge's normal curvature, (n_j - n_i) . (p_j - p_i) / |p_j - p_i|^2, is the vertex's second fundamental
    form along the edge's direction; the form (vertical, horizontal and twist terms, in the tangent frame whose
    first axis is the vertical's projection) is fitted to a vertex's edges by least squares, and its vertical
    term is the profile's curvature.
    """
    v = np.asarray(vertices, np.float64)
    n_ref = int(reference.edges.max()) + 1
    if v.ndim < 2 or v.shape[-1] != 3 or v.shape[-2] < n_ref or not np.all(np.isfinite(v)):
        raise ValueError(f"vertices must be finite, of shape (..., V, 3) on the reference's topology (V >= {n_ref}), "
                         f"got {v.shape}")
    flat = v.reshape((-1,) + v.shape[-2:])
    e, n_v = reference.edges, v.shape[-2]
    tail, head = np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]]  # each edge from both of its ends
    out = np.empty((len(flat), len(reference.scored)))
    for i, body in enumerate(flat):  # one body at a time: its normals need the whole mesh
        normal = vertex_normals(body, reference.faces)
        basis, d = _frame_basis(body, normal, tail, head)  # II(t, t) = a c^2 + b s^2 + 2 c cs
        kappa = ((normal[head] - normal[tail]) * d).sum(1) / np.maximum((d * d).sum(1), 1e-18)
        gram = _gram(basis, tail, n_v)[reference.scored]
        rhs = np.stack([np.bincount(tail, basis[:, j] * kappa, n_v) for j in range(3)], 1)[reference.scored]
        out[i] = np.linalg.solve(gram + 1e-9 * np.eye(3), rhs[..., None])[:, 0, 0]
    return out.reshape(v.shape[:-2] + (len(reference.scored),))


def ring_scores(vertices: Float[np.ndarray, "*B V 3"], measurements: Float[np.ndarray, "*B 19"],
                reference: RingReference) -> Float[np.ndarray, "*B"]:
    """Per body, the largest band of unusual vertical curvature on the scored vertices: robust std from the
    K_NEAREST reference bodies of its measurements, averaged SMOOTHING times along the horizontal edges."""
    curvature = meridian_curvature(vertices, reference)
    lead = curvature.shape[:-1]
    curvature = curvature.reshape(-1, curvature.shape[-1])
    q = np.asarray(measurements, np.float64)
    if q.shape != lead + (19,) or not np.all(np.isfinite(q)):
        raise ValueError(f"measurements must be finite, of shape {lead + (19,)} (the bodies' 19), got {q.shape}")
    q = q.reshape(-1, 19)
    out = np.empty(len(curvature))
    for i in range(len(curvature)):
        nearest = np.argsort(np.linalg.norm((reference.measurements - q[i]) / reference.scale, axis=1))[:K_NEAREST]
        like = reference.curvatures[nearest]
        median = np.median(like, 0)
        spread = _MAD_SCALE * np.median(np.abs(like - median), 0)
        z = (curvature[i] - median) / np.maximum(spread, max(_MIN_SPREAD * np.median(spread), _LEAST_SPREAD))
        for _ in range(SMOOTHING):
            z = reference.horizontal @ z
        out[i] = np.abs(z).max()
    return out.reshape(lead)
