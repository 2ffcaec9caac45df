"""Bodies written on another topology: Anny's own, or the SPRING release's (12 500 vertices, 25 000 triangles).

A user of the release's tools (its control points, part colouring and
meshes) takes our bodies on their topology: every SPRING vertex is a fixed
place on Anny's surface (the shipped correspondence ``anny_to_spring.npz``,
:mod:`jaxbody.data.retopology`, derived by
``tools/derive_spring_correspondence.py``), and the triangles are the
release's (``spring_faces.npz``, from its mean meshes by
``tools/derive_spring_faces.py``; MIT, (c) 2019 Yanhong Zeng). No vertex
position of the release ships: a SPRING-topology body is our Anny body,
carried. Its measurements stay those of the Anny mesh it was carried from;
measured by the release's own control points, the carried bodies differ from
them by what ``docs/spring_topology.md`` reports.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
from jaxtyping import Float, Int

from jaxbody.data.faces import topology_faces
from jaxbody.data.retopology import carry_bodies, read_correspondence
from jaxbody.errors import FileFormatError

__all__ = ["TOPOLOGIES", "on_topology", "spring_faces", "SPRING_FACES", "SPRING_CORRESPONDENCE"]

TOPOLOGIES = ("anny", "spring")
_HERE = Path(__file__).resolve().parent
SPRING_FACES = _HERE / "spring_faces.npz"
SPRING_CORRESPONDENCE = _HERE / "anny_to_spring.npz"
SPRING_VERTICES = 12500


def spring_faces() -> Int[np.ndarray, "25000 3"]:
    """The SPRING topology's (25000, 3) int32 triangles, 0-based, as the release lists them."""
    faces = topology_faces("spring")
    if faces is None or faces.shape != (2 * SPRING_VERTICES, 3) or faces.min() < 0 or faces.max() >= SPRING_VERTICES:
        raise FileFormatError(f"{SPRING_FACES} holds no SPRING triangles: reinstall jaxbody")
    return faces.astype(np.int32)


@functools.cache
def _spring():
    """The shipped correspondence and triangles, read once a process (a batch writes a SPRING mesh per row)."""
    faces = spring_faces()
    faces.setflags(write=False)  # shared by every caller
    return read_correspondence(SPRING_CORRESPONDENCE), faces


CHUNK = 64  # bodies carried at once


def on_topology(vertices: Float[np.ndarray, "*N V 3"], faces: Int[np.ndarray, "F 3"], topology: str
                ) -> tuple[np.ndarray, np.ndarray]:
    """A body (or a batch, ``*N``), metres, as a mesh of ``topology`` (one of TOPOLOGIES): (vertices, faces).

    ``anny`` gives the body back as it is. ``spring`` carries an Anny body (13 718 vertices) through the
    shipped correspondence onto SPRING's 12 500 vertices and the release's triangles, placed as every body
    jaxbody writes (Z up, metres, feet on the floor: SPRING's soles sit a few millimetres above Anny's lowest
    vertex, so the carried surface is set down by that much). A body already on SPRING's topology (a model
    trained on the release's meshes) is given back with its own triangles.
    """
    if topology not in TOPOLOGIES:
        raise ValueError(f"unknown topology {topology!r}: use one of {', '.join(TOPOLOGIES)}")
    v = np.asarray(vertices, np.float32)
    if v.ndim < 2 or v.shape[-1] != 3:
        raise ValueError(f"vertices must have shape (..., V, 3), got {v.shape}")
    if topology == "anny" or (v.shape[-2] == SPRING_VERTICES and len(faces) == 2 * SPRING_VERTICES):
        return v, np.asarray(faces)
    corr, triangles = _spring()
    if v.shape[-2] != corr.n_source_vertices:
        raise ValueError(f"a body of {v.shape[-2]} vertices cannot be written on SPRING's topology: the shipped "
                         f"correspondence carries Anny bodies ({corr.n_source_vertices} vertices)")
    # In chunks: carry_bodies holds a (n, layers, 12500, 3, 3) intermediate, 1.8 GB for a thousand bodies at once.
    flat = v.reshape(-1, *v.shape[-2:])
    carried = np.concatenate([np.asarray(carry_bodies(corr, flat[i:i + CHUNK])) for i in range(0, len(flat), CHUNK)])
    carried = carried.reshape(*v.shape[:-2], *carried.shape[-2:])
    # Set down, not re-centred: the x-y box of SPRING's hands is not Anny's, and the body must stay where it was.
    carried[..., 2] -= carried[..., 2].min(-1, keepdims=True)
    return carried, triangles
