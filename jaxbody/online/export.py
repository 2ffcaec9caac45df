"""A body written as a file: in a named pose, on a topology, a GLB rigged with Anny's skeleton.

A ``.glb`` of a body on Anny's topology is a skinned glTF: the mesh bound in
the training pose, the joints regressed for this body
(:mod:`jaxbody.data.rig`), the pose as the joint nodes' rotations, so a viewer
shows the pose and an animator can change it. Every other format (and a GLB on
the SPRING topology, which has no skinning weights) holds the posed vertices.
The measurements of a body are those of the standing training pose (``a``)
whatever pose it is written in.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxbody.data.mesh_io import MESH_FORMATS, mesh_bytes
from jaxbody.deformation.named_poses import POSES

__all__ = ["body_bytes", "save_body", "POSES"]


def _check(vertices, pose: str, topology: str):
    from jaxbody.data.output_topology import TOPOLOGIES

    if pose not in POSES:
        raise ValueError(f"unknown pose {pose!r}: use one of {', '.join(POSES)} (a is the training pose)")
    if topology not in TOPOLOGIES:
        raise ValueError(f"unknown topology {topology!r}: use one of {', '.join(TOPOLOGIES)}")
    if np.ndim(vertices) != 2:
        raise ValueError(f"one body is written to a file: got vertices of shape {np.shape(vertices)}; write a "
                         "batch's bodies one by one (save_body(path, batch.vertices[i], batch.faces)) or with "
                         "jaxbody reshape --table")


def body_bytes(vertices: np.ndarray, faces: np.ndarray, file_type: str, *, pose: str = "a",
               topology: str = "anny") -> bytes:
    """The body (vertices (V, 3) metres, Z up; faces (F, 3)) encoded as ``file_type`` (one of MESH_FORMATS), in
    ``pose``, on ``topology``. Only a body on Anny's topology has a skeleton: posed, or rigged in a GLB; another
    body (a model trained on SPRING meshes) is written as it is, in the training pose."""
    from jaxbody.data.rig import load_rig
    from jaxbody.deformation.named_poses import pose_parts

    _check(vertices, pose, topology)
    if file_type not in MESH_FORMATS:
        raise ValueError(f"cannot write a {file_type!r} mesh: use one of {', '.join(MESH_FORMATS)}")
    rig = load_rig()
    v = np.asarray(vertices, np.float64)  # kept in double precision for the formats that store it
    anny = v.shape == (rig.n_vertices, 3)
    if not anny and pose != "a":
        raise ValueError(f"only a body on Anny's topology ({rig.n_vertices} vertices) has a skeleton to pose; this "
                         f"one has {len(v)}: write it in the training pose (pose='a')")
    if not np.isfinite(v).all():
        raise ValueError("the body has vertices that are not finite numbers (NaN or infinite): nothing was written")
    if anny and (pose != "a" or (file_type == "glb" and topology == "anny")):
        joints, rotations, out, lift = (np.asarray(a) for a in pose_parts(rig, v.astype(np.float32), pose))
        if file_type == "glb" and topology == "anny":
            from jaxbody.data.gltf import Skeleton

            skeleton = Skeleton(labels=rig.labels, parents=rig.parents, joints=joints.astype(np.float64),
                                rotations=rotations, skin_joints=np.asarray(rig.skin_joints),
                                skin_weights=np.asarray(rig.skin_weights), shift=(0.0, 0.0, float(lift)))
            return mesh_bytes(v, faces, file_type, skeleton)
        v = out
    if topology != "anny":
        from jaxbody.data.output_topology import on_topology

        v, faces = on_topology(v, faces, topology)
    return mesh_bytes(v, faces, file_type)


def save_body(path: str | Path, vertices: np.ndarray, faces: np.ndarray, *, pose: str = "a",
              topology: str = "anny") -> Path:
    """Write the body to ``path`` (format from the suffix: .obj, .ply, .glb, .stl, .off), atomically."""
    from jaxbody.data.atomic import atomic_write_bytes

    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in MESH_FORMATS:
        raise ValueError(f"cannot write {path.name}: use a .obj, .ply, .glb, .stl or .off file name")
    return atomic_write_bytes(path, body_bytes(vertices, faces, fmt, pose=pose, topology=topology))
