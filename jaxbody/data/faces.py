"""A topology's face list, and meshes of it: the shipped faces, compared up to each quad's diagonal, and an
STL's vertex numbering recovered from its face order.

Anny triangulates its quads when it builds its model, and two builds may
split a few quads along the other diagonal (one machine's 13 718-vertex
bodies then differ from another's in 12 of 27 420 triangles), so a mesh is of
Anny's topology when its triangles are the shipped ones (``anny_faces.npz``,
derived by ``tools/derive_anny_topology.py``) up to those diagonals
(:func:`same_up_to_diagonals`). Measuring does not depend on it: a definition
measures the volume on its own faces.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from jaxbody.data.container import read_container

__all__ = ["topology_faces", "restore_vertex_order", "same_up_to_diagonals", "face_set", "MAX_FLIPPED_SHARE", "FORMAT",
           "FORMAT_VERSION"]

FORMAT, FORMAT_VERSION = "jaxbody.Topology", 1
MAX_FLIPPED_SHARE = 0.01  # of the faces: at most this many may be quads split along the other diagonal


def topology_faces(name: str) -> np.ndarray | None:
    """The (F, 3) faces of a topology that ships with jaxbody ("anny"), or None."""
    path = Path(str(resources.files("jaxbody.data") / f"{name}_faces.npz"))
    if not name.isidentifier() or not path.exists():
        return None
    return read_container(path, FORMAT, FORMAT_VERSION, required=("faces",), remedy="reinstall jaxbody")[1]["faces"]


def restore_vertex_order(vertices: np.ndarray, faces: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
    """A mesh of topology ``name`` with its vertices renumbered as that topology's, from its face order.

    Triangle i of the mesh is taken for triangle i of the topology, so each of
    its corners names a vertex; a quad split along the other diagonal (another
    Anny build) names two of its corners wrongly, so each vertex takes the
    position most of its corners give it, and the triangles that disagree with
    that numbering must be such quads, split the other way. Returns
    ``(vertices, faces)`` in the topology's numbering, or the
    mesh as given when it is not one (another face count, or corners that the
    topology joins lying apart): :func:`check_body_mesh` then says why.
    """
    reference = topology_faces(name)
    v, f = np.asarray(vertices, np.float64), np.asarray(faces)
    if reference is None or f.shape != reference.shape or len(v) == 0 or f.min() < 0 or f.max() >= len(v):
        return vertices, faces
    corners = v[f]  # (F, 3, 3): each triangle's corner positions
    tol = 1e-9 * max(float(np.ptp(v)), 1.0)
    # Each vertex takes the position most of its corners give it: a flipped quad names two of its corners
    # wrongly, but every vertex has several triangles around it.
    slots = np.column_stack([reference.reshape(-1), corners.reshape(-1, 3)])
    rows, counts = np.unique(slots, axis=0, return_counts=True)
    order = np.lexsort((-counts, rows[:, 0]))
    first = order[np.r_[True, np.diff(rows[order, 0]) != 0]]
    out = np.full((int(reference.max()) + 1, 3), np.nan)
    out[rows[first, 0].astype(np.int64)] = rows[first, 1:]
    with np.errstate(invalid="ignore"):
        agree = (np.abs(out[reference] - corners) <= tol).all(axis=(1, 2))
    if np.isnan(out).any() or (~agree).mean() > MAX_FLIPPED_SHARE:
        return vertices, faces
    if not agree.all():
        # The disagreeing triangles, renumbered by their corners' positions, must be the topology's quads split
        # along their other diagonal.
        ids = np.unique(reference[~agree])
        index = {tuple(p): i for i, p in zip(ids, out[ids])}
        try:
            renumbered = np.array([[index[tuple(p)] for p in tri] for tri in corners[~agree]])
        except KeyError:
            return vertices, faces
        mine = reference.copy()
        mine[~agree] = renumbered
        if not same_up_to_diagonals(mine, reference):
            return vertices, faces
    return out, reference


def same_up_to_diagonals(faces: np.ndarray, reference: np.ndarray) -> bool:
    """Are two (F, 3) face lists the same triangles, but for quads split along the other diagonal?

    Triangles are compared as vertex sets (order and winding aside). Those of
    one list that the other lacks must pair up, two sharing an edge, into the
    same quads (four vertices) as the other list's, and there may be at most
    MAX_FLIPPED_SHARE of them.
    """
    f, r = np.asarray(faces), np.asarray(reference)
    if f.shape != r.shape or f.ndim != 2 or f.shape[1] != 3:
        return False
    if np.array_equal(f, r):
        return True
    mine, theirs = face_set(f), face_set(r)
    extra, lacking = mine - theirs, theirs - mine
    if len(extra) != len(lacking) or len(extra) > MAX_FLIPPED_SHARE * len(r):
        return False
    return _in_quads(extra, _quads(lacking)) and _in_quads(lacking, _quads(extra))


def _quads(triangles: set) -> set:
    """The quads (4-vertex frozensets) that two of the triangles sharing an edge make."""
    tri = [frozenset(t) for t in triangles]
    return {a | b for i, a in enumerate(tri) for b in tri[i + 1:] if len(a & b) == 2}


def _in_quads(triangles: set, quads: set) -> bool:
    """Does every triangle lie in one of the quads (so it splits that quad along some diagonal)?"""
    return all(any(frozenset(t) <= q for q in quads) for t in triangles)


def face_set(faces: np.ndarray) -> set:
    """The triangles as sorted vertex triples (order and winding aside)."""
    return set(map(tuple, np.sort(np.asarray(faces, np.int64), axis=1).tolist()))
