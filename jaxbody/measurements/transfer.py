"""Carrying a measurement definition from one topology to another by correspondence.

Given a body of topology A registered onto a body of topology B (the two
surfaces lie on each other), every path point of A's definition is placed on
the surface of B at its closest point, and stored there as barycentric
weights of the three corners of B's triangle. The paths keep their order and
their kind (open path or closed loop), so a definition carried this way means
what the original means, on the other mesh.

Measurements that are not paths on B's own definition ``keep`` (there:
height as the vertical extent, weight as the enclosed volume) are taken over
from it rather than carried.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float, Int

from jaxbody.data.mesh_graph import vertex_normals
from jaxbody.data.surface import closest_surface_points
from jaxbody.measurements.definition import MeasurementDefinition
from jaxbody.measurements.measure import path_points

__all__ = ["closest_surface_points", "carry_definition"]

def carry_definition(
    source: MeasurementDefinition,
    source_vertices: Float[np.ndarray, "Vs 3"],
    source_faces: Int[np.ndarray, "Fs 3"],
    target_vertices: Float[np.ndarray, "Vt 3"],
    target_faces: Int[np.ndarray, "Ft 3"],
    keep: MeasurementDefinition,
    *,
    reference_vertices: Float[np.ndarray, "Vt 3"] | None = None,
    native: dict[int, tuple[np.ndarray, np.ndarray]] | None = None,
) -> tuple[MeasurementDefinition, dict[int, dict]]:
    """``source``'s paths carried onto the target topology.

    Args:
        source: the definition to carry (its topology is ``source_vertices``'s).
        source_vertices: (Vs, 3) metres, a body of the source topology.
        source_faces: (Fs, 3) its triangles (for the surface normals).
        target_vertices: (Vt, 3) metres, a body of the target topology lying on
            ``source_vertices``' surface (a registration of it).
        target_faces: (Ft, 3) the target triangles path points may land on (a
            surface, without parts inside the body).
        keep: a definition of the target topology whose non-path measurements
            (``vertical_extent``, ``volume``), volume faces and density are kept.
        reference_vertices: (Vt, 3) the target body in the population's pose,
            which fixes each loop's plane; default ``target_vertices``.
        native: {measurement index: (corners (K, 3), weights (K, 3))} paths of
            the target's own kept instead of carried (where the registration
            cannot carry one well).

    Each point goes to its closest point on the target surface, so the paths
    keep the source's polyline lengths (the release's loops are not plane
    sections; a plane section of the same body is about 5 % shorter). A point
    only lands on a triangle facing the way the source surface faces there (a
    thin gap between two parts, such as a hand held at the hip, has the two
    surfaces facing each other).

    Returns:
        The carried definition, and for each carried measurement index a dict:
        ``how`` it was carried and ``gap``, the (n,) distance in metres from each
        source point to the target surface (the registration's gap there).
    """
    if keep.n_vertices != len(target_vertices):
        raise ValueError(
            f"keep is a definition of {keep.n_vertices} vertices but the target body has {len(target_vertices)}"
        )
    target = np.asarray(target_vertices, np.float64)
    faces = np.asarray(target_faces, np.int64)
    reference = target if reference_vertices is None else np.asarray(reference_vertices, np.float64)
    points = np.asarray(path_points(source, np.asarray(source_vertices, np.float32)), np.float64)
    normals = np.asarray(path_points(source, vertex_normals(np.asarray(source_vertices, np.float64),
                                                            np.asarray(source_faces, np.int64))), np.float64)
    which = np.asarray(source.point_measurement)
    paths = ("open", "closed")
    kinds = list(keep.kinds)
    basis = np.asarray(keep.plane_basis, np.float64).copy()
    corners, weights, owner, nxt, report = [], [], [], [], {}
    for m in range(len(source.kinds)):
        if source.kinds[m] not in paths or keep.kinds[m] not in paths or not (which == m).any():
            continue
        kind = kinds[m] = source.kinds[m]
        c, w, gap = closest_surface_points(points[which == m], target, faces, normals=normals[which == m])
        if m in (native or {}):
            c, w = native[m]
        report[m] = dict(how="kept (the target's own)" if m in (native or {}) else "closest points", gap=gap)
        start = sum(len(x) for x in corners)
        corners.append(c)
        weights.append(w)
        owner.append(np.full(len(c), m))
        link = np.arange(start + 1, start + len(c) + 1)
        link[-1] = start if kind == "closed" else start + len(c) - 1
        nxt.append(link)
        if kind == "closed":
            on_ref = np.einsum("pk,pkd->pd", w, reference[c])
            basis[m] = np.linalg.svd(on_ref - on_ref.mean(0), full_matrices=False)[2][:2]
        else:
            basis[m] = 0.0
    return MeasurementDefinition(
        point_vertices=np.concatenate(corners).astype(np.int32),
        point_weights=np.concatenate(weights).astype(np.float32),
        point_next=np.concatenate(nxt).astype(np.int32),
        point_measurement=np.concatenate(owner).astype(np.int32),
        plane_basis=basis.astype(np.float32),
        volume_faces=np.asarray(keep.volume_faces, np.int32),
        n_vertices=keep.n_vertices,
        kinds=tuple(kinds),
        density=keep.density,
        topology=keep.topology,
    ), report
