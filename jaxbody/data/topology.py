"""Is this mesh a body of the definition's topology? Checked before a mesh is measured.

A measurement definition names vertices, so it only measures meshes of its
own topology with the vertices in its order; anything else gives numbers
without meaning (a mesh in mm weighs 6e10 kg, one with the same vertex count
in another order weighs a tonne). :func:`check_body_mesh` refuses, with the
reason and the fix:

- coordinates that are not finite;
- a vertex count other than the definition's;
- another face list: for a topology whose faces ship with jaxbody (Anny's,
  ``anny_faces.npz``, derived by ``tools/derive_anny_topology.py``) the same
  triangles up to the diagonal each quad is split along (Anny triangulates
  its quads when it builds its model, and two builds may split a few quads
  the other way: :func:`same_up_to_diagonals`), otherwise every face the
  definition measures the volume on must be a face of the mesh;
- a mesh not of a standing body's size (0.3 to 3 m tall, with a hint naming
  every unit it could be in: mm, cm, inches, feet, the one that makes an
  ordinary adult's height first) or not Z-up;
- vertices in another order: along a real body's edges neighbours are close
  (a median edge about 0.4 % of the height on Anny and SPRING), while shuffled
  vertices join points across the body (tens of %);
- a spike: a vertex far from its ring of neighbours, or an edge far longer
  than a body's longest (a broken mesh: a single vertex 1 m up reads the
  height 54 % too tall, which the median edge does not see);
- a body leaning: its long axis tilted from z beyond MAX_TILT (a body tilted
  20 degrees reads 3 % short).

Scanner coordinates (a body 1e5 m from the origin) lose millimetres in the
float32 that measuring runs in: :func:`centred` moves a mesh to the origin in
float64 first, and refuses coordinates too large for float64 itself.

An STL keeps no vertex numbering: :func:`restore_vertex_order` gives a mesh of
a shipped topology its numbering back from the order of its triangles (which
every STL writer keeps), so a body written as STL measures as it was.
"""

from __future__ import annotations

import numpy as np

from jaxbody.data.faces import face_set, same_up_to_diagonals, topology_faces

__all__ = ["check_body_mesh", "centred", "unit_hint", "tilt_degrees", "ring_offsets", "spike_vertex", "HEIGHT_RANGE",
           "MAX_EDGE_SHARE", "MAX_TILT", "MAX_RING_OFFSET", "MAX_EDGE_RATIO", "MAX_COORDINATE"]

HEIGHT_RANGE = (0.3, 3.0)  # m: the z-extent of a mesh taken for a standing body
MAX_EDGE_SHARE = 0.03  # median edge length over the height; a body's is about 0.004
# The figures below are of ten Anny bodies in their A-pose (synthesize("female" and "male", n=5, seed=1)) and the
# SPRING mean meshes (../shared/spring/female_mean.obj, male_mean.obj).
ORDINARY_HEIGHT = (1.2, 2.3)  # m: an adult's height; a unit hint that gives one comes first
# Degrees between z and the principal axis of the vertices: Anny 1.2 to 1.9, SPRING 1.4 (female) and 0.9 (male).
# Tilting a body by 5 degrees reads its height up to 0.8 % off (the A-pose's feet and hands reach higher or lower),
# by 20 degrees 1.3 to 3 % short.
MAX_TILT = 5.0
# A vertex's distance from the centroid of its neighbours over their mean distance from it (:func:`ring_offsets`):
# at most 1.14 on each Anny body, 1.44 and 1.21 on SPRING; a vertex moved 1 m: 35 to 280 (Anny's crown, whose ring
# is about 2 cm wide, reaches 5 when moved 10 cm up; SPRING's when moved 2 cm).
MAX_RING_OFFSET = 5.0
# The longest edge over the median edge: Anny 8.6 to 12.3, SPRING 4.8 and 5.0. Catches spikes of a few vertices
# together, which keep each other in their rings (two vertices moved 1 m up read 3.0 by ring offset, 156 by edge).
MAX_EDGE_RATIO = 40.0
# m: float64 spaces coordinates this large 1.2e-7 m apart, 80 times finer than the 0.01 mm a measurement keeps;
# it keeps 0.01 mm up to about 4.5e10 m.
MAX_COORDINATE = 1e9
_UNITS = (("millimetres", 1000.0, "1/1000"), ("centimetres", 100.0, "1/100"), ("inches", 1 / 0.0254, "0.0254"),
          ("feet", 1 / 0.3048, "0.3048"))  # (name, units a metre, the scale that makes metres)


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
        if not same_up_to_diagonals(f, reference):
            raise ValueError(f"{source} has {len(v)} vertices like an {topology} body but another face list: it is "
                             f"not an {topology} mesh with its vertices in order, so the definition cannot measure it")
    else:
        missing = len(face_set(np.asarray(definition.volume_faces)) - face_set(f))
        if missing:
            raise ValueError(f"{source} lacks {missing} of the faces the {topology!r} definition measures the volume "
                             "on: it is another topology, or its vertices are renumbered")
    extent = np.ptp(v, axis=0)
    height = float(extent[2])
    if extent.max() == 0:
        raise ValueError(f"{source}: all its vertices are at one point")
    if not HEIGHT_RANGE[0] <= height <= HEIGHT_RANGE[1]:
        hint = unit_hint(height)
        if hint:
            raise ValueError(f"{source} is {height:.4g} units tall, not a body's height in metres (jaxbody's unit): "
                             f"{hint}")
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
        spike = spike_vertex(v, f)
        if spike is not None:
            offset = float(np.linalg.norm(v[spike] - _ring_centres(v, _edges(f))[0][spike]))
            raise ValueError(f"{source} is broken: vertex {spike} sticks out {100 * offset:.0f} cm from its "
                             "neighbours (a spike, which would be measured as part of the body): move it back "
                             "between its neighbours or repair the mesh")
    tilt = tilt_degrees(v)
    if tilt > MAX_TILT:
        raise ValueError(f"{source} leans: its long axis is {tilt:.0f} degrees from z (a standing body's is within "
                         f"{MAX_TILT:g}), so its height and lengths would read short: level it, rotating it to "
                         "stand along z")


def unit_hint(height: float) -> str:
    """Which units a mesh ``height`` units tall may be in, as a sentence ("" if none gives a standing body).

    Every unit in which it is 0.3 to 3 m tall is named with its scale to metres,
    the one that makes an ordinary adult's height (ORDINARY_HEIGHT) first: 65
    units are inches (1.65 m) before centimetres (0.65 m). Where none makes an
    ordinary height (8.2 units: 2.51 m in feet) the unit is named as a guess,
    not as what the mesh looks like: a body scaled by another factor is in no
    unit, and following a confident hint would measure a giant.
    """
    low, high = ORDINARY_HEIGHT
    fits = [(height / per_m, unit, scale) for unit, per_m, scale in _UNITS
            if HEIGHT_RANGE[0] <= height / per_m <= HEIGHT_RANGE[1]]
    fits.sort(key=lambda fit: max(low - fit[0], fit[0] - high, 0.0))  # an ordinary height first, then the nearest
    said = [f"in {unit} ({metres:.2f} m tall: scale it by {scale})" for metres, unit, scale in fits]
    if fits and not low <= fits[0][0] <= high:  # no unit gives an adult's height: a guess, said as one
        what = "shorter" if fits[0][0] < low else "taller"
        return (f"no unit makes it a standing body of an ordinary adult's height ({low:g} to {high:g} m); if it is "
                f"{', or '.join(said)}, it is {what} than nearly every adult")
    return f"it looks like it is {', or else '.join(said)}" if said else ""


def _edges(faces: np.ndarray) -> np.ndarray:
    """The (E, 2) distinct edges of (F, 3) triangles, each as (lower index, higher index)."""
    f = np.asarray(faces, np.int64)
    pairs = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    return np.unique(pairs, axis=0)


def _ring_centres(vertices: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each vertex's ring: the centroid (V, 3) of its neighbours along ``edges`` and its mean radius (V,), the
    neighbours' mean distance from that centroid (m). A vertex on no edge gets its own position and radius 0."""
    v = np.asarray(vertices, np.float64)
    a, b = edges[:, 0], edges[:, 1]
    degree = np.bincount(edges.ravel(), minlength=len(v)).astype(np.float64)
    total = np.zeros_like(v)
    np.add.at(total, a, v[b])
    np.add.at(total, b, v[a])
    centre = np.where(degree[:, None] > 0, total / np.maximum(degree, 1)[:, None], v)
    radius = np.zeros(len(v))
    np.add.at(radius, a, np.linalg.norm(v[b] - centre[a], axis=1))
    np.add.at(radius, b, np.linalg.norm(v[a] - centre[b], axis=1))
    return centre, radius / np.maximum(degree, 1)


def ring_offsets(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V,) each vertex's distance from the centroid of its neighbours over their mean distance from it (scale-free).

    A vertex of a smooth surface lies about in its ring (a body's at most 1.44, at
    a fingertip or the crown); one pulled out of the surface lies its pull over
    the ring's radius away. 0 where the ring has no width (neighbours at one
    point: a degenerate mesh, judged by its edges instead).
    """
    v = np.asarray(vertices, np.float64)
    centre, radius = _ring_centres(v, _edges(faces))
    off = np.linalg.norm(v - centre, axis=1)
    return np.divide(off, radius, out=np.zeros_like(off), where=radius > 0)


def spike_vertex(vertices: np.ndarray, faces: np.ndarray) -> int | None:
    """The index of a vertex that sticks out of the surface of (V, 3) vertices and (F, 3) faces, or None.

    A spike is a vertex more than MAX_RING_OFFSET ring radii from its ring of
    neighbours (:func:`ring_offsets`), or an end of an edge more than
    MAX_EDGE_RATIO times the median edge (a few vertices pulled out together);
    of the two ends, the one farther out of its ring. The worst is named.
    """
    v = np.asarray(vertices, np.float64)
    ratio = ring_offsets(v, faces)
    worst = int(np.argmax(ratio))
    if ratio[worst] > MAX_RING_OFFSET:
        return worst
    edges = _edges(faces)
    lengths = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    longest = int(np.argmax(lengths))
    if lengths[longest] > MAX_EDGE_RATIO * np.median(lengths):
        a, b = (int(i) for i in edges[longest])
        return a if ratio[a] >= ratio[b] else b
    return None


def tilt_degrees(vertices: np.ndarray) -> float:
    """The angle (degrees) between z and a body's long axis, the principal axis of its (V, 3) vertices."""
    v = np.asarray(vertices, np.float64)
    d = v - v.mean(axis=0)
    axis = np.linalg.eigh(d.T @ d)[1][:, -1]  # the eigenvector of the largest eigenvalue: the long axis
    return float(np.degrees(np.arccos(min(abs(axis[2]), 1.0))))


def centred(vertices: np.ndarray, source: str = "the mesh") -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) in metres moved in float64 to the origin, before anything measures them in float32.

    Scanner coordinates put a body far from the origin (1e5 m), where float32
    spaces numbers 8 mm apart: measured so, its girths read 90 to 115 % too large.
    Moved first in float64 (which keeps 0.01 mm out to 4.5e10 m), it measures as
    at home. The origin goes to the centre of the floor of the bounding box
    (between a standing body's feet).

    Returns:
        (float64 (V, 3) vertices moved, the (3,) offset taken off them in m): the
        mesh as given is ``moved + offset``.

    Raises:
        ValueError: vertices not (V, 3), not finite, or beyond MAX_COORDINATE m
            (float64 itself no longer keeps the body's shape to 0.01 mm there).
    """
    v = np.asarray(vertices, np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise ValueError(f"{source}: vertices must have shape (V, 3), got {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError(f"{source} has NaN or infinite vertex coordinates")
    far = float(np.abs(v).max())
    if far > MAX_COORDINATE:
        raise ValueError(f"{source} has coordinates up to {far:.3g} m from the origin, beyond {MAX_COORDINATE:.0e} m "
                         "where even float64 no longer keeps a body's shape to 0.01 mm: export it again with "
                         "coordinates near the origin (in its scanner's own frame, not a world frame)")
    low, high = v.min(axis=0), v.max(axis=0)
    offset = np.array([(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, low[2]])
    return v - offset, offset
