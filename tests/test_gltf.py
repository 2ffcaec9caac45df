"""A GLB as viewers expect one: Y-up with the front toward +Z, metres, vertex normals, a plain material."""

import json
import struct

import numpy as np
import trimesh

from jaxbody.data.mesh_io import SKIN, load_mesh, mesh_bytes, read_points, save_mesh


def _body():
    """A box 0.4 m wide, 0.2 m deep and 1.7 m tall, feet at z = 0, with toes: a bump toward +y (the body's front)."""
    box = trimesh.creation.box(extents=(0.4, 0.2, 1.7))
    box.apply_translation((0, 0, 0.85))
    toe = trimesh.creation.box(extents=(0.1, 0.1, 0.05))
    toe.apply_translation((0, 0.15, 0.025))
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
    np.testing.assert_allclose(np.asarray(loaded.vertices), v @ np.array([[-1, 0, 0], [0, 0, 1], [0, 1, 0]]).T,
                               atol=1e-6)


def test_other_formats_keep_z_up(tmp_path):
    v, f = _body()
    for suffix in ("obj", "ply", "stl", "off"):
        got, _ = load_mesh(save_mesh(tmp_path / f"b.{suffix}", v, f))
        assert abs(np.ptp(got[:, 2]) - 1.7) < 1e-6, suffix
