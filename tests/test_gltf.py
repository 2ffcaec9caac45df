"""A GLB as viewers expect one: Y-up with the front toward +Z, metres, vertex normals, a plain material; the other
formats Z-up, and the OBJ writer against trimesh's reader."""

import json
import struct

import numpy as np
import pytest
import trimesh

from jaxbody.data.gltf import SKIN
from jaxbody.data.mesh_io import load_mesh, mesh_bytes, read_points, save_mesh


def _body():
    """A box 0.4 m wide, 0.2 m deep and 1.7 m tall, feet at z = 0, with toes: a bump toward -y (the body's front,
    as on every jaxbody body: Anny faces -y)."""
    box = trimesh.creation.box(extents=(0.4, 0.2, 1.7))
    box.apply_translation((0, 0, 0.85))
    toe = trimesh.creation.box(extents=(0.1, 0.1, 0.05))
    toe.apply_translation((0, -0.15, 0.025))
    both = trimesh.util.concatenate([box, toe])
    return np.asarray(both.vertices), np.asarray(both.faces)


def _gltf(data: bytes) -> dict:
    assert data[:4] == b"glTF" and struct.unpack("<I", data[4:8])[0] == 2
    n = struct.unpack("<I", data[12:16])[0]
    return json.loads(data[20:20 + n])


def test_a_glb_stands_up_faces_forward_and_has_normals_and_a_material():
    v, f = _body()
    doc = _gltf(mesh_bytes(v, f, "glb"))
    primitive = doc["meshes"][0]["primitives"][0]
    assert set(primitive["attributes"]) >= {"POSITION", "NORMAL"}
    position = doc["accessors"][primitive["attributes"]["POSITION"]]
    lo, hi = np.array(position["min"]), np.array(position["max"])
    np.testing.assert_allclose(hi - lo, [0.4, 1.7, 0.3], atol=1e-6)  # tall along Y, body and toes deep along Z
    assert lo[1] == 0.0 and hi[2] > -lo[2]  # feet on Y = 0, the toes toward +Z
    material = doc["materials"][primitive["material"]]
    np.testing.assert_allclose(material["pbrMetallicRoughness"]["baseColorFactor"], SKIN, atol=1 / 255)  # 8 bits
    assert material["pbrMetallicRoughness"]["metallicFactor"] == 0.0


def test_a_glb_is_read_back_z_up_in_its_vertex_order(tmp_path):
    v, f = _body()
    got, faces = load_mesh(save_mesh(tmp_path / "b.glb", v, f))
    np.testing.assert_allclose(got, v, atol=1e-6)
    assert (faces == f).all()
    np.testing.assert_allclose(read_points(tmp_path / "b.glb"), v, atol=1e-6)
    # Normals point out of the body in the file's frame too (trimesh's, from the faces, turned to Y-up).
    loaded = trimesh.load(tmp_path / "b.glb", force="mesh", process=False)
    # glTF's frame: +Y up, the front toward +Z, the body's left (+x in jaxbody) toward +X.
    np.testing.assert_allclose(np.asarray(loaded.vertices), v @ np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]]).T,
                               atol=1e-6)
    doc = _gltf((tmp_path / "b.glb").read_bytes())
    normals = _accessor(doc, (tmp_path / "b.glb").read_bytes(), doc["meshes"][0]["primitives"][0]["attributes"]
                        ["NORMAL"])
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-6)
    # Outward: on the side of trimesh's own vertex normals of the mesh in glTF's frame (another weighting).
    theirs = trimesh.Trimesh(np.asarray(loaded.vertices), f, process=False).vertex_normals
    assert (np.sum(normals * theirs, axis=1) > 0.5).all()


def _accessor(doc: dict, data: bytes, i: int) -> np.ndarray:
    """The values of accessor i of a GLB (float32 or unsigned int components, tightly packed)."""
    acc = doc["accessors"][i]
    view = doc["bufferViews"][acc["bufferView"]]
    n = struct.unpack("<I", data[12:16])[0]
    start = 20 + n + 8 + view.get("byteOffset", 0)
    dtype = {5126: "<f4", 5125: "<u4", 5123: "<u2"}[acc["componentType"]]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc["type"]]
    return np.frombuffer(data[start:start + view["byteLength"]], dtype).reshape(acc["count"], width)


def test_other_formats_keep_z_up(tmp_path):
    v, f = _body()
    for suffix in ("obj", "ply", "stl", "off"):
        got, _ = load_mesh(save_mesh(tmp_path / f"b.{suffix}", v, f))
        assert abs(np.ptp(got[:, 2]) - 1.7) < 1e-6, suffix


def test_obj_written_here_reads_back_in_trimesh(tmp_path):
    """The OBJ writer is jaxbody's own (no trimesh import on a one-body command): trimesh reads it back as the
    same mesh, vertex order and all, to the 8 decimals it writes."""
    v, f = _body()
    v = v + np.array([1234.5, -0.001, 2.0])  # far from the origin and negative: OBJ is text, nothing is lost
    path = save_mesh(tmp_path / "b.obj", v, f)
    loaded = trimesh.load(path, process=False, force="mesh")
    np.testing.assert_allclose(np.asarray(loaded.vertices), v, atol=1e-8)
    assert (np.asarray(loaded.faces) == f).all()
    with pytest.raises(ValueError, match=r"\(V, 3\) vertices"):
        mesh_bytes(v[:, :2], f, "obj")
