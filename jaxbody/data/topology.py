"""Is this mesh a body of the definition's topology? Checked before a mesh is measured.

A measurement definition names vertices, so it only measures meshes of its
own topology with the vertices in its order; anything else gives numbers
without meaning (a mesh in mm weighs 6e10 kg, one with the same vertex count
in another order weighs a tonne). :func:`check_body_mesh` refuses, with the
reason and the fix:

- coordinates that are not finite;
- a vertex count other than the definition's;
- another face list: for a topology whose faces ship with jaxbody (Anny's,
  ``anny_faces.npz``, derived by ``tools/derive_anny_topology.py``) the exact
  list, otherwise every face the definition measures the volume on must be a
  face of the mesh;
- a mesh not of a standing body's size (0.3 to 3 m tall, with a hint when it
  looks like mm or cm) or not Z-up;
- vertices in another order: along a real body's edges neighbours are close
  (a median edge about 0.4 % of the height on Anny and SPRING), while shuffled
  vertices join points across the body (tens of %).

An STL keeps no vertex numbering: :func:`restore_vertex_order` gives a mesh of
a shipped topology its numbering back from the order of its triangles (which
every STL writer keeps), so a body written as STL measures as it was.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from jaxbody.data.container import read_container

__all__ = ["check_body_mesh", "restore_vertex_order", "topology_faces", "HEIGHT_RANGE", "MAX_EDGE_SHARE"]

HEIGHT_RANGE = (0.3, 3.0)  # m: the z-extent of a mesh taken for a standing body
MAX_EDGE_SHARE = 0.03  # median edge length over the height; a body's is about 0.004
FORMAT, FORMAT_VERSION = "jaxbody.Topology", 1


def topology_faces(name: str) -> np.ndarray | None:
    """The (F, 3) faces of a topology that ships with jaxbody ("anny"), or None."""
    path = Path(str(resources.files("jaxbody.data") / f"{name}_faces.npz"))
    if not name.isidentifier() or not path.exists():
        return None
    return read_container(path, FORMAT, FORMAT_VERSION, required=("faces",), remedy="reinstall jaxbody")[1]["faces"]


def restore_vertex_order(vertices: np.ndarray, faces: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
    """A mesh of topology ``name`` with its vertices renumbered as that topology's, from its face order.

    Returns ``(vertices, faces)`` in the topology's numbering, or the mesh as
    given when it is not one (another face count, or corners that the
    topology joins lying apart): :func:`check_body_mesh` then says why.
    """
    reference = topology_faces(name)
    v, f = np.asarray(vertices, np.float64), np.asarray(faces)
    if reference is None or f.shape != reference.shape or len(v) == 0 or f.min() < 0 or f.max() >= len(v):
        return vertices, faces
    out = np.full((int(reference.max()) + 1, 3), np.nan)
    out[reference.reshape(-1)] = v[f.reshape(-1)]
    with np.errstate(invalid="ignore"):
        spread = np.abs(out[reference.reshape(-1)] - v[f.reshape(-1)]).max()
    if np.isnan(out).any() or not spread <= 1e-9 * max(float(np.ptp(v)), 1.0):
        return vertices, faces
    return out, reference


def _face_set(faces: np.ndarray) -> set:
    return set(map(tuple, np.sort(np.asarray(faces, np.int64), axis=1).tolist()))


def check_body_mesh(vertices: np.ndarray, faces: np.ndarray, definition, source: str = "the mesh") -> None:
    """Refuse a mesh that the definition cannot measure (see the module docstring). ``source`` names it.

    Raises:
        ValueError: with what is wrong and how to fix it.
    """
    v, f = np.asarray(vertices, np.float64), np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise ValueError(f"{source}: vertices must have shape (V, 3), got {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError(f"{source} has NaN or infinite vertex coordinates")
    topology = definition.topology
    if len(v) != definition.n_vertices:
        raise ValueError(f"{source} has {len(v)} vertices but the {topology!r} measurement definition is for "
                         f"{definition.n_vertices}: measure it with the definition of its own topology")
    reference = topology_faces(topology)
    if reference is not None:
        if f.shape != reference.shape or not np.array_equal(f, reference):
            raise ValueError(f"{source} has {len(v)} vertices like an {topology} body but another face list: it is "
                             f"not an {topology} mesh with its vertices in order, so the definition cannot measure it")
    else:
        missing = len(_face_set(np.asarray(definition.volume_faces)) - _face_set(f))
        if missing:
            raise ValueError(f"{source} lacks {missing} of the faces the {topology!r} definition measures the volume "
                             "on: it is another topology, or its vertices are renumbered")
    extent = np.ptp(v, axis=0)
    height = float(extent[2])
    if extent.max() == 0:
        raise ValueError(f"{source}: all its vertices are at one point")
    if not HEIGHT_RANGE[0] <= height <= HEIGHT_RANGE[1]:
        for factor, unit in ((1000.0, "millimetres"), (100.0, "centimetres")):
            if HEIGHT_RANGE[0] <= height / factor <= HEIGHT_RANGE[1]:
                raise ValueError(f"{source} is {height:.0f} units tall: it looks like it is in {unit}; jaxbody "
                                 f"meshes are in metres: scale it by 1/{factor:.0f}")
        raise ValueError(f"{source} is {height:.3g} m tall (z-extent): not the size of a standing body "
                         f"({HEIGHT_RANGE[0]:g} to {HEIGHT_RANGE[1]:g} m); check its units")
    if height < 0.5 * extent.max():
        raise ValueError(f"{source} is {height:.2f} m along z but {extent.max():.2f} m along "
                         f"{'xyz'[int(np.argmax(extent))]}: jaxbody bodies stand along z (Z-up); turn it upright")
    if len(f):
        edges = np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1)
        share = float(np.median(edges)) / height
        if share > MAX_EDGE_SHARE:
            raise ValueError(f"{source}: its median edge is {100 * share:.0f} % of its height (a body's is about "
                             "0.4 %): its vertices are not in the topology's order")
