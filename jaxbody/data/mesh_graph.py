"""Mesh graph queries and placement, one implementation each.

Topology (edges, connected parts, the graph Laplacian, closing holes) comes
from trimesh's graph routines where trimesh has them; vertex normals and floor
placement are small vectorized functions. None of them reorders or merges
vertices: vertex i stays vertex i.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Float, Int

__all__ = ["edges", "face_pairs", "largest_part", "laplacian", "vertex_normals", "face_areas", "vertex_areas",
           "floor_shift", "place_on_floor", "closed_surface", "smooth_basis"]


def _mesh(faces: np.ndarray, n_vertices: int):
    import trimesh

    faces = np.asarray(faces, np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must be triangles of shape (F, 3), got {faces.shape}")
    return trimesh.Trimesh(np.zeros((n_vertices, 3)), faces, process=False, validate=False)


def edges(faces: Int[np.ndarray, "F 3"], n_vertices: int) -> Int[np.ndarray, "E 2"]:
    """(E, 2) the unique undirected edges, each (lower index, higher index)."""
    return np.asarray(_mesh(faces, n_vertices).edges_unique, np.int64)


def face_pairs(faces: Int[np.ndarray, "F 3"], n_vertices: int) -> Int[np.ndarray, "E 2"]:
    """(E, 2) the two faces of every interior edge (an edge on a hole's boundary has one and is left out)."""
    return np.asarray(_mesh(faces, n_vertices).face_adjacency, np.int64)


def largest_part(faces: Int[np.ndarray, "F 3"], n_vertices: int) -> Float[np.ndarray, " V"]:
    """(V,) bool: the vertices of the mesh's largest connected part (by vertex count).

    Models such as Anny carry separate inner parts (eyes, tongue) that a scan
    never sees and a deformation gradient cannot place.
    """
    import trimesh

    labels = trimesh.graph.connected_component_labels(edges(faces, n_vertices), node_count=n_vertices)
    used = np.zeros(n_vertices, bool)
    used[np.asarray(faces).ravel()] = True
    counts = np.bincount(labels[used], minlength=labels.max() + 1)
    return labels == counts.argmax()


def laplacian(faces: Int[np.ndarray, "F 3"], n_vertices: int, weights=None):
    """The (V, V) graph Laplacian D - A of the mesh's edges (unit weights unless given per edge), a
    ``scipy.sparse.csr_matrix`` (scipy imported here: the request path never builds one)."""
    import scipy.sparse as sp

    e = edges(faces, n_vertices)
    w = np.ones(len(e)) if weights is None else np.asarray(weights, np.float64)
    adj = sp.coo_matrix((w, (e[:, 0], e[:, 1])), shape=(n_vertices, n_vertices))
    adj = (adj + adj.T).tocsr()
    return (sp.diags(np.asarray(adj.sum(1)).ravel()) - adj).tocsr()


def vertex_normals(vertices: Float[np.ndarray, "V 3"], faces: Int[np.ndarray, "F 3"]) -> Float[np.ndarray, "V 3"]:
    """(V, 3) area-weighted unit vertex normals, float64 numpy (zero at a vertex no face uses)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.stack([np.bincount(f.ravel(), weights=np.repeat(fn[:, k], 3), minlength=len(v)) for k in range(3)], 1)
    return n / (np.linalg.norm(n, axis=1, keepdims=True) + 1e-12)


def face_areas(vertices: Float[np.ndarray, "V 3"], faces: Int[np.ndarray, "F 3"]) -> Float[np.ndarray, " F"]:
    """(F,) triangle areas (square metres for vertices in metres), float64 numpy."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    return 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)


def vertex_areas(vertices: Float[np.ndarray, "V 3"], faces: Int[np.ndarray, "F 3"]) -> Float[np.ndarray, " V"]:
    """(V,) each vertex's share of the surface: a third of the area of every face around it."""
    f = np.asarray(faces, np.int64)
    return np.bincount(f.ravel(), weights=np.repeat(face_areas(vertices, f) / 3, 3), minlength=len(vertices))


def floor_shift(lo, hi):
    """The translation (..., 3) that puts a bounding box [lo, hi] (..., 3) on the floor: min z = 0, x-y centred."""
    xp = jnp if isinstance(lo, jnp.ndarray) else np
    return xp.concatenate([(lo[..., :2] + hi[..., :2]) / 2, lo[..., 2:]], axis=-1)


def place_on_floor(vertices: Float[np.ndarray, "*N V 3"] | Float[jax.Array, "*N V 3"]):
    """Bodies translated so that min z = 0 and their x-y bounding box is centred at 0.

    numpy in, float32 numpy out; a JAX array in, a JAX array out (jit-able).
    """
    if isinstance(vertices, jnp.ndarray):
        lo, hi = vertices.min(axis=-2, keepdims=True), vertices.max(axis=-2, keepdims=True)
        return vertices - floor_shift(lo, hi)
    v = np.asarray(vertices, dtype=np.float32)
    lo, hi = v.min(axis=-2, keepdims=True), v.max(axis=-2, keepdims=True)
    return v - floor_shift(lo, hi)


def closed_surface(faces: Int[np.ndarray, "F 3"], n_vertices: int) -> Int[np.ndarray, "Fc 3"]:
    """Faces of a closed, consistently wound surface, for an enclosed volume.

    Every hole (boundary loop) is capped by a fan of triangles from its first
    vertex, wound like the surface around it, and the winding is then made
    consistent. A topology-only operation: it does not look at positions.
    """
    import trimesh

    mesh = _mesh(faces, n_vertices)
    f = np.asarray(mesh.faces, np.int64)
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    # A directed edge whose reverse is not an edge lies on a hole's boundary.
    key = directed[:, 0] * n_vertices + directed[:, 1]
    boundary = directed[~np.isin(key, directed[:, 1] * n_vertices + directed[:, 0])]
    caps = []
    if len(boundary):
        nxt = dict(zip(boundary[:, 0].tolist(), boundary[:, 1].tolist()))
        seen: set[int] = set()
        for start in list(nxt):
            if start in seen:
                continue
            loop = [start]
            seen.add(start)
            while nxt.get(loop[-1], start) != start:
                loop.append(nxt[loop[-1]])
                if loop[-1] in seen:  # a boundary that touches itself: close it here
                    break
                seen.add(loop[-1])
            loop = loop[::-1]  # reversed, so the cap's winding matches the surface around the hole
            caps += [(loop[0], loop[i], loop[i + 1]) for i in range(1, len(loop) - 1)]
    closed = trimesh.Trimesh(np.zeros((n_vertices, 3)), np.concatenate([f, np.asarray(caps, np.int64).reshape(-1, 3)]),
                             process=False, validate=False)
    if not closed.is_winding_consistent:
        trimesh.repair.fix_winding(closed)
    return np.asarray(closed.faces, dtype=np.int32)


def smooth_basis(faces: np.ndarray, n_vertices: int, k: int = 24) -> np.ndarray:
    """(V, k) the k lowest-frequency eigenvectors of the mesh's graph Laplacian (orthonormal)."""
    import scipy.sparse.linalg as spla

    lap = laplacian(faces, n_vertices)
    # Shift-invert about a small negative value: the smallest eigenpairs, fast and stable.
    _, vecs = spla.eigsh(lap.tocsc(), k=k, sigma=-1e-3, which="LM")
    return vecs.astype(np.float32)
