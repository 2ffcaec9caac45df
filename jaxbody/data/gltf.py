"""A body as a binary glTF 2.0 (GLB) as viewers expect one, rigged when given a skeleton.

glTF is Y-up, metres, with the asset's front toward +Z and its left toward +X
(the specification; Blender's importer, three.js and Unity stand a body up by
it). jaxbody's frame is Z-up with the body facing -Y and its left at +X, so a
GLB is written through the rotation (x, y, z) -> (x, z, -y)
(:data:`Y_UP`). Every GLB has vertex normals and a plain skin-tone material;
a rigged one (:class:`Skeleton`) also has a joint node a bone, named as
Anny's, with its rest translation from its parent and the pose as its rotation,
a skin with inverse bind matrices (the mesh is bound in the training pose,
the rest frames world-aligned), and 4 influences a vertex (``JOINTS_0``,
``WEIGHTS_0``: what three.js and Unity read).
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass

import numpy as np

__all__ = ["Skeleton", "glb_bytes", "Y_UP", "SKIN"]

#: Row-vector rotation from jaxbody's Z-up frame to glTF's Y-up: ``v_gltf = v @ Y_UP.T``, ``v = v_gltf @ Y_UP``.
Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
SKIN = (0.87, 0.72, 0.62, 1.0)  # the plain material: linear RGBA, a light skin tone, not metallic
_FLOAT, _UINT, _USHORT = 5126, 5125, 5123
_ARRAY, _ELEMENTS = 34962, 34963


@dataclass(frozen=True)
class Skeleton:
    """A skeleton to bind a body to, in jaxbody's frame (metres, Z up).

    labels: J bone names; parents: each bone's parent (-1 for the root, parents first);
    joints: (J, 3) rest heads; rotations: (J, 3, 3) each bone's local rotation in the pose to show (identity:
    the rest pose), world-aligned as :mod:`jaxbody.deformation.skinning` defines them;
    skin_joints, skin_weights: (V, 4) each vertex's bones and weights (rows sum to one);
    shift: (3,) a translation of the posed body as a whole (metres; a sitting body set down on the floor).
    """

    labels: tuple[str, ...]
    parents: tuple[int, ...]
    joints: np.ndarray
    rotations: np.ndarray
    skin_joints: np.ndarray
    skin_weights: np.ndarray
    shift: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _quaternion(r: np.ndarray) -> np.ndarray:
    """(J, 4) unit quaternions (x, y, z, w), glTF's order, of (J, 3, 3) rotations (Shepperd's method)."""
    r = np.asarray(r, np.float64)
    q = np.empty((len(r), 4))
    tr = np.trace(r, axis1=1, axis2=2)
    diag = np.stack([r[:, 0, 0], r[:, 1, 1], r[:, 2, 2]], 1)
    big = np.argmax(np.column_stack([diag, tr]), axis=1)
    for case in range(4):  # four branches, each for the rows it is stable for (not a loop over joints)
        m = r[big == case]
        if case == 3:
            s = 2 * np.sqrt(1 + np.trace(m, axis1=1, axis2=2))
            q[big == case] = np.column_stack([(m[:, 2, 1] - m[:, 1, 2]) / s, (m[:, 0, 2] - m[:, 2, 0]) / s,
                                              (m[:, 1, 0] - m[:, 0, 1]) / s, s / 4])
            continue
        i, j, k = case, (case + 1) % 3, (case + 2) % 3
        s = 2 * np.sqrt(1 + m[:, i, i] - m[:, j, j] - m[:, k, k])
        out = np.empty((len(m), 4))
        out[:, i], out[:, 3] = s / 4, (m[:, k, j] - m[:, j, k]) / s
        out[:, j], out[:, k] = (m[:, j, i] + m[:, i, j]) / s, (m[:, k, i] + m[:, i, k]) / s
        q[big == case] = out
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _normals(v: np.ndarray, faces: np.ndarray) -> np.ndarray:
    from jaxbody.data.mesh_graph import vertex_normals

    n = vertex_normals(v, faces)
    n[np.linalg.norm(n, axis=1) < 0.5] = (0.0, 1.0, 0.0)  # a vertex no face uses: any unit normal (glTF asks one)
    return n


class _Buffer:
    """The binary chunk, its buffer views and accessors, each view 4-byte aligned."""

    def __init__(self):
        self.data, self.views, self.accessors = bytearray(), [], []

    def add(self, array: np.ndarray, component: int, kind: str, target: int | None = None, bounds=False) -> int:
        raw = np.ascontiguousarray(array).tobytes()
        view = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(raw)}
        if target is not None:
            view["target"] = target
        self.data += raw + b"\0" * (-len(raw) % 4)
        self.views.append(view)
        acc = {"bufferView": len(self.views) - 1, "componentType": component, "count": int(len(array)), "type": kind}
        if bounds:
            acc["min"], acc["max"] = array.min(0).tolist(), array.max(0).tolist()
        self.accessors.append(acc)
        return len(self.accessors) - 1


def glb_bytes(vertices: np.ndarray, faces: np.ndarray, skeleton: Skeleton | None = None) -> bytes:
    """A GLB of the body (vertices (V, 3) metres, Z up; faces (F, 3)), rigged when ``skeleton`` is given."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"a mesh is (V, 3) vertices and (F, 3) triangles, got {v.shape} and {f.shape}")
    if not np.isfinite(v).all():
        raise ValueError("a GLB's vertices must be finite numbers: the mesh has NaN or infinite ones")
    buf = _Buffer()
    attributes = {"POSITION": buf.add((v @ Y_UP.T).astype("<f4"), _FLOAT, "VEC3", _ARRAY, bounds=True),
                  "NORMAL": buf.add((_normals(v, f) @ Y_UP.T).astype("<f4"), _FLOAT, "VEC3", _ARRAY)}
    indices = buf.add(f.reshape(-1).astype("<u4"), _UINT, "SCALAR", _ELEMENTS)
    body = {"name": "body", "mesh": 0}
    nodes, roots, skins = [body], [0], []
    if skeleton is not None:
        s = skeleton
        if len(s.skin_joints) != len(v):
            raise ValueError(f"the skeleton skins {len(s.skin_joints)} vertices, the body has {len(v)}")
        if not len(s.labels) == len(s.parents) == len(s.joints) == len(s.rotations):
            raise ValueError("a skeleton's labels, parents, joints and rotations must be as many")
        if any(not -1 <= p < c for c, p in enumerate(s.parents)) or not np.isfinite(s.joints).all():
            raise ValueError("a skeleton's parents must come before their children (-1 for a root), its joints finite")
        attributes["JOINTS_0"] = buf.add(s.skin_joints.astype("<u2"), _USHORT, "VEC4", _ARRAY)
        attributes["WEIGHTS_0"] = buf.add(s.skin_weights.astype("<f4"), _FLOAT, "VEC4", _ARRAY)
        heads = np.asarray(s.joints, np.float64) @ Y_UP.T
        parent = np.asarray(s.parents)
        offsets = heads - np.where(parent[:, None] >= 0, heads[np.maximum(parent, 0)], 0.0)
        offsets[parent < 0] += np.asarray(s.shift, np.float64) @ Y_UP.T
        bind = np.tile(np.eye(4), (len(heads), 1, 1))
        bind[:, :3, 3] = -heads  # rest frames world-aligned: the inverse bind is a translation
        ibm = buf.add(bind.transpose(0, 2, 1).reshape(len(heads), 16).astype("<f4"), _FLOAT, "MAT4")
        quats = _quaternion(Y_UP @ np.asarray(s.rotations, np.float64) @ Y_UP.T)
        first = len(nodes)
        for c, label in enumerate(s.labels):  # the node list itself, written once a bone
            node = {"name": label, "translation": offsets[c].tolist()}
            if not np.allclose(quats[c], (0, 0, 0, 1), atol=1e-7):
                node["rotation"] = quats[c].tolist()
            children = [first + int(k) for k in np.flatnonzero(parent == c)]
            if children:
                node["children"] = children
            nodes.append(node)
        tops = [first + int(c) for c in np.flatnonzero(parent < 0)]
        roots += tops
        body["skin"] = 0
        skins.append({"name": "anny", "inverseBindMatrices": ibm, "joints": list(range(first, first + len(s.labels))),
                      **({"skeleton": tops[0]} if len(tops) == 1 else {})})
    doc = {"asset": {"version": "2.0", "generator": "jaxbody"}, "scene": 0, "scenes": [{"nodes": roots}],
           "nodes": nodes, "meshes": [{"name": "body", "primitives": [
               {"attributes": attributes, "indices": indices, "material": 0, "mode": 4}]}],
           "materials": [{"name": "skin", "doubleSided": False, "pbrMetallicRoughness": {
               "baseColorFactor": list(SKIN), "metallicFactor": 0.0, "roughnessFactor": 0.8}}],
           "accessors": buf.accessors, "bufferViews": buf.views, "buffers": [{"byteLength": len(buf.data)}]}
    if skins:
        doc["skins"] = skins
    text = json.dumps(doc, separators=(",", ":"), allow_nan=False).encode()
    text += b" " * (-len(text) % 4)
    size = 12 + 8 + len(text) + 8 + len(buf.data)
    return (struct.pack("<4sII", b"glTF", 2, size) + struct.pack("<I4s", len(text), b"JSON") + text
            + struct.pack("<I4s", len(buf.data), b"BIN\0") + bytes(buf.data))
