"""Rigged bodies: Anny's skeleton placed for a body (the joint regressor), linear blend skinning, the named poses,
the skinned GLB (read back by a glTF skinning of its own here, by Blender and by the Khronos validator), the CLI,
the API and the batch."""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from jaxbody.data.gltf import Y_UP
from jaxbody.data.rig import load_rig, regress_joints
from jaxbody.deformation.named_poses import POSES, pose_parts, posed
from jaxbody.deformation.skinning import identity_pose, skin
from jaxbody.online.export import body_bytes

ROOT = Path(__file__).resolve().parents[1]
# CI installs Blender and the validator and sets this: there a missing tool fails instead of skipping.
REQUIRED = os.environ.get("JAXBODY_REQUIRE_EXPORT_TOOLS") == "1"


def _tool_missing(what: str):
    if REQUIRED:
        pytest.fail(f"{what} is required here (JAXBODY_REQUIRE_EXPORT_TOOLS=1) and was not found")
    pytest.skip(f"needs {what}")


@pytest.fixture(scope="module")
def rig():
    return load_rig()


@pytest.fixture(scope="module")
def body():
    """An ordinary man from the shipped model: 178 cm, 78 kg."""
    from jaxbody.model.file import load_model

    return load_model(sex="male").reshape({"height": 1780.0, "weight": 78.0})


def _axis_rotation(axis, degrees):
    a = np.radians(degrees)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]], float)
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k


def test_the_shipped_rig_is_consistent(rig):
    assert len(rig.labels) == len(rig.parents) == 104 and rig.parents[0] == -1
    assert all(0 <= p < c for c, p in enumerate(rig.parents) if c)
    np.testing.assert_allclose(np.asarray(rig.regressor_weights).sum(1), 1.0, atol=1e-4)
    np.testing.assert_allclose(np.asarray(rig.skin_weights).sum(1), 1.0, atol=1e-6)
    assert np.asarray(rig.skin_weights).min() >= 0 and rig.n_vertices == 13718
    with pytest.raises(ValueError, match="no bone 'elbow'"):
        rig.index("elbow")


def test_joints_follow_a_rigid_motion_of_the_body(rig, body):
    """Affine weights: the joints of a turned and moved body are the body's joints turned and moved."""
    r, t = _axis_rotation(np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8]), 70.0), np.array([2, -1, .5])
    j = np.asarray(regress_joints(rig, jnp.asarray(body.vertices)))
    moved = np.asarray(regress_joints(rig, jnp.asarray(body.vertices @ r.T + t, jnp.float32)))
    np.testing.assert_allclose(moved, j @ r.T + t, atol=2e-5)
    with pytest.raises(ValueError, match=r"\(13718, 3\) vertices"):
        regress_joints(rig, jnp.zeros((100, 3)))


@pytest.mark.slow
def test_skinning_rest_pose_is_the_body_and_one_turn_moves_only_its_limb(rig, body):
    v = jnp.asarray(body.vertices)
    j = regress_joints(rig, v)
    np.testing.assert_allclose(np.asarray(skin(rig, v, j, identity_pose(rig))), body.vertices, atol=1e-6)
    c = rig.index("upperarm01.L")
    rotations = identity_pose(rig).at[c].set(jnp.asarray(_axis_rotation(np.array([0.0, 1.0, 0.0]), -45.0),
                                                         jnp.float32))
    out = np.asarray(skin(rig, v, j, rotations))
    moved = np.linalg.norm(out - body.vertices, axis=1)
    below = {c} | {b for b in range(len(rig.parents)) if _descends(rig.parents, b, c)}
    share = np.where(np.isin(np.asarray(rig.skin_joints), list(below)), np.asarray(rig.skin_weights), 0).sum(1)
    assert moved[share == 0].max() < 1e-6  # nothing off the arm moves
    # A vertex wholly on the arm turns rigidly about the shoulder's head by 45 degrees.
    whole = share > 0.9999
    head = np.asarray(j)[c]
    expected = (body.vertices[whole] - head) @ _axis_rotation(np.array([0.0, 1.0, 0.0]), -45.0).T + head
    np.testing.assert_allclose(out[whole], expected, atol=1e-5)


def _descends(parents, b, c):
    while b >= 0:
        if b == c:
            return True
        b = parents[b]
    return False


@pytest.mark.slow
def test_named_poses_do_what_they_say(rig, body):
    v = body.vertices
    span = lambda x: np.ptp(x[:, 0])  # noqa: E731
    t = np.asarray(posed(rig, v, "t"))
    assert span(t) - span(v) > 0.10  # the goal: the T-pose at least 10 cm wider than the A-pose
    joints, rotations, sitting, _ = (np.asarray(a) for a in pose_parts(rig, v, "sitting"))
    from jaxbody.deformation.skinning import world_pose

    _, rt, _, _ = pose_parts(rig, v, "t")
    jt = np.asarray(world_pose(rig.parents, jnp.asarray(joints), rt)[1])  # the posed skeleton's heads
    for side in "LR":  # T: the arm from shoulder to wrist level and straight out
        arm = jt[rig.index(f"wrist.{side}")] - jt[rig.index(f"upperarm01.{side}")]
        assert abs(arm[2]) < 0.01 * np.linalg.norm(arm) and abs(arm[1]) < 0.01 * np.linalg.norm(arm)
    js = np.asarray(world_pose(rig.parents, jnp.asarray(joints), jnp.asarray(rotations))[1])
    for side in "LR":  # sitting: the thigh level, the shin plumb
        thigh = js[rig.index(f"lowerleg01.{side}")] - js[rig.index(f"upperleg01.{side}")]
        shin = js[rig.index(f"foot.{side}")] - js[rig.index(f"lowerleg01.{side}")]
        assert abs(thigh[2]) < 0.02 * np.linalg.norm(thigh) and thigh[1] < 0  # forward is -y
        assert np.linalg.norm(shin[:2]) < 0.02 * np.linalg.norm(shin)
    relaxed = np.asarray(posed(rig, v, "relaxed"))
    assert span(relaxed) < span(v) and relaxed[:, 2].min() == pytest.approx(v[:, 2].min(), abs=1e-6)
    np.testing.assert_array_equal(np.asarray(posed(rig, v, "a")), v)
    with pytest.raises(ValueError, match="unknown pose 'tpose'"):
        posed(rig, v, "tpose")


def _chunk(data: bytes):
    n = struct.unpack("<I", data[12:16])[0]
    return json.loads(data[20:20 + n]), data[20 + n + 8:]


def _values(doc, binary, i):
    acc = doc["accessors"][i]
    view = doc["bufferViews"][acc["bufferView"]]
    dtype = {5126: "<f4", 5125: "<u4", 5123: "<u2"}[acc["componentType"]]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc["type"]]
    raw = binary[view["byteOffset"]:view["byteOffset"] + view["byteLength"]]
    return np.frombuffer(raw, dtype).reshape(acc["count"], width)


def _trs(node):
    """A glTF node's local matrix from its translation and (x, y, z, w) rotation."""
    m = np.eye(4)
    x, y, z, w = node.get("rotation", (0, 0, 0, 1))
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = node.get("translation", (0, 0, 0))
    return m


@pytest.mark.parametrize("pose", POSES)
def test_the_glb_skinned_as_gltf_says_is_the_posed_body(rig, body, pose):
    """glTF's own skinning rule, computed here from the file alone (node hierarchy, inverse bind matrices,
    JOINTS_0 / WEIGHTS_0), gives the body in the pose, Y-up: what a viewer shows."""
    doc, binary = _chunk(body_bytes(body.vertices, body.faces, "glb", pose=pose))
    attrs = doc["meshes"][0]["primitives"][0]["attributes"]
    v = _values(doc, binary, attrs["POSITION"]).astype(np.float64)
    joints = _values(doc, binary, attrs["JOINTS_0"]).astype(int)
    weights = _values(doc, binary, attrs["WEIGHTS_0"]).astype(np.float64)
    skin_ = doc["skins"][0]
    ibm = _values(doc, binary, skin_["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
    world = {}

    def walk(i, parent):
        world[i] = parent @ _trs(doc["nodes"][i])
        for c in doc["nodes"][i].get("children", ()):
            walk(c, world[i])

    walk(skin_["skeleton"], np.eye(4))
    mats = np.stack([world[n] @ ibm[k] for k, n in enumerate(skin_["joints"])])
    h = np.column_stack([v, np.ones(len(v))])
    shown = np.einsum("vk,vkij,vj->vi", weights, mats[joints], h)[:, :3]
    np.testing.assert_allclose(shown, np.asarray(posed(rig, body.vertices, pose)) @ Y_UP.T, atol=2e-5)
    assert {n["name"] for n in doc["nodes"][1:]} == set(rig.labels)
    np.testing.assert_allclose(weights.sum(1), 1.0, atol=1e-6)


def test_other_formats_hold_the_posed_vertices_and_a_batch_or_other_mesh_is_refused(tmp_path, rig, body):
    from jaxbody.data.mesh_io import load_mesh

    got, _ = load_mesh(body.save(tmp_path / "t.ply", pose="t"))
    np.testing.assert_allclose(got, np.asarray(posed(rig, body.vertices, "t")), atol=1e-5)
    with pytest.raises(ValueError, match="one body is written"):
        body_bytes(np.stack([body.vertices] * 2), body.faces, "obj")
    with pytest.raises(ValueError, match="unknown pose"):
        body.save(tmp_path / "x.glb", pose="T")
    assert not (tmp_path / "x.glb").exists()
    with pytest.raises(ValueError, match="only a body on Anny's topology"):
        body_bytes(body.vertices[:100], body.faces[:10], "obj", pose="t")


def _validator():
    folder = os.environ.get("JAXBODY_GLTF_VALIDATOR")
    node = shutil.which("node")
    if not (node and folder and (Path(folder) / "node_modules" / "gltf-validator").is_dir()):
        _tool_missing("node and the gltf-validator npm package (JAXBODY_GLTF_VALIDATOR=its install folder)")
    return node, Path(folder)


@pytest.mark.slow
@pytest.mark.parametrize("pose", ["a", "sitting"])
def test_the_khronos_validator_finds_nothing(tmp_path, mini_model, pose):
    node, folder = _validator()
    path = mini_model.reshape({"height": 1700.0, "weight": 70.0}).save(tmp_path / "b.glb", pose=pose)
    script = ("const v=require('gltf-validator');const d=new Uint8Array(require('fs').readFileSync(process.argv[1]));"
              "v.validateBytes(d).then(r=>console.log(JSON.stringify(r.issues)))")
    out = subprocess.run([node, "-e", script, str(path)], capture_output=True, text=True, check=True,
                         env={**os.environ, "NODE_PATH": str(folder / "node_modules")})
    issues = json.loads(out.stdout)
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"][:5]


@pytest.mark.slow
def test_blender_imports_an_armature_whose_upper_arm_moves_the_hand_not_the_feet(tmp_path, mini_model):
    blender = shutil.which("blender")
    if blender is None:
        _tool_missing("Blender (Debian's blender package, with python3-numpy)")
    body = mini_model.reshape({"height": 1700.0, "weight": 70.0})
    # Debian's Blender embeds the system Python; started from another Python (pyenv's, a venv's) it would take
    # that one's prefix from PATH and miss Debian's numpy, which its glTF importer needs.
    env = {**os.environ, **({"PYTHONHOME": "/usr"} if blender.startswith("/usr/bin/") else {})}

    def run(pose):
        path = body.save(tmp_path / f"{pose}.glb", pose=pose)
        script, report = ROOT / "tests" / "blender_pose.py", tmp_path / f"{pose}.json"
        done = subprocess.run([blender, "-b", "--factory-startup", "--python-exit-code", "1", "--python", str(script),
                               "--", str(path), str(report)], capture_output=True, text=True, timeout=300, env=env)
        assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
        return json.loads(report.read_text())

    a = run("a")
    assert a["armatures"] == 1 and a["meshes"] == 1 and a["bones"] == 104 and a["n_vertices"] == 13718
    assert a["hand_moved"] > 0.20 and a["feet_moved"] < 0.001  # the goal, with the upper arm turned 45 degrees
    assert a["hand_vertices"] > 100 and a["feet_vertices"] > 100
    t = run("t")  # Blender's skinning of the file's pose: the bounds of our own T-pose (Blender is Z-up too)
    ours = np.asarray(posed(load_rig(), body.vertices, "t"))
    np.testing.assert_allclose(t["lo"], ours.min(0), atol=1e-3)
    np.testing.assert_allclose(t["hi"], ours.max(0), atol=1e-3)


@pytest.mark.slow
def test_cli_writes_a_posed_rigged_body_and_says_the_measurements_are_the_a_poses(tmp_path, mini_model_path):
    out = tmp_path / "me.glb"
    run = subprocess.run([sys.executable, "-m", "jaxbody.cli", "reshape", "--model", str(mini_model_path),
                          "height=170cm", "weight=65kg", "--pose", "t", "-o", str(out), "--json"],
                         capture_output=True, text=True, check=True)
    said = json.loads(run.stdout)
    assert said["pose"] == "t" and said["measured_in_pose"] == "a"
    doc, _ = _chunk(out.read_bytes())
    assert "skins" in doc and any("rotation" in n for n in doc["nodes"])
    bad = subprocess.run([sys.executable, "-m", "jaxbody.cli", "reshape", "--model", str(mini_model_path),
                          "height=170cm", "--pose", "tpose"], capture_output=True, text=True)
    assert bad.returncode == 2 and "invalid choice: 'tpose'" in bad.stderr


def test_quaternions_are_scipys():
    from scipy.spatial.transform import Rotation

    from jaxbody.data.gltf import _quaternion

    axes = np.random.default_rng(3).normal(size=(500, 3))
    turns = Rotation.random(2000, random_state=4)
    near_half = Rotation.from_rotvec((np.pi - 1e-7) * axes / np.linalg.norm(axes, axis=1, keepdims=True))
    for r in (turns, near_half, Rotation.from_rotvec(np.pi * np.eye(3)), Rotation.identity(3)):
        ours, theirs = _quaternion(r.as_matrix()), r.as_quat()  # both (x, y, z, w)
        np.testing.assert_allclose(np.abs(np.sum(ours * theirs, axis=1)), 1.0, atol=1e-9)  # q and -q are one turn


def test_bad_bodies_are_refused_before_a_file_appears(tmp_path, rig, body):
    bad = body.vertices.copy()
    bad[5] = np.nan
    for suffix in ("obj", "glb"):
        with pytest.raises(ValueError, match="not finite"):
            body_bytes(bad, body.faces, suffix)
    with pytest.raises(ValueError, match="not finite"):
        from jaxbody.online.export import save_body

        save_body(tmp_path / "nan.glb", bad, body.faces)
    assert not (tmp_path / "nan.glb").exists()
    with pytest.raises(ValueError, match=r"jax.vmap this function for a batch"):
        posed(rig, np.stack([body.vertices] * 2), "sitting")
    far = body.vertices.astype(np.float64) + 1e5
    with pytest.raises(ValueError, match="float32 coordinates"):
        body_bytes(far, body.faces, "glb")  # a GLB stores float32: refused, as an unrigged one is
    from jaxbody.data.mesh_io import read_obj

    (tmp_path / "far.obj").write_bytes(body_bytes(far, body.faces, "obj"))  # an OBJ keeps double precision
    np.testing.assert_allclose(read_obj(tmp_path / "far.obj")[0], far, atol=1e-7)


def test_a_body_of_another_topology_is_written_as_it_is_and_not_posed(body):
    from jaxbody.data.mesh_io import mesh_bytes

    v, f = body.mesh("spring")  # a body of 12 500 vertices, as a model trained on SPRING meshes makes
    for suffix in ("obj", "glb"):
        assert body_bytes(v, f, suffix) == mesh_bytes(v, f, suffix)
    with pytest.raises(ValueError, match="only a body on Anny's topology"):
        body_bytes(v, f, "obj", pose="t")


@pytest.mark.slow
@pytest.mark.parametrize("pose", POSES[1:])
def test_our_skinning_is_annys_own_for_the_same_turns(rig, pose):
    """Anny's own skinning (its joints, all 9 weights a vertex) of its bodies turned by our pose's rotations,
    given as its 'world-orient' deltas, against ours (regressed joints, 4 weights): an independent implementation."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("derive_rig", ROOT / "tools" / "derive_rig.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    v, _, params = tool.anny_bodies("male", 3, seed=555)  # a seed no derivation used
    ours, rotations = [], []
    for b in v:
        _, r, out, _ = pose_parts(rig, b.astype(np.float32), pose)
        ours.append(np.asarray(out))
        rotations.append(np.asarray(r))
    theirs = tool.anny_posed(params, np.stack(rotations))
    theirs[..., 2] += (v[..., 2].min(1) - theirs[..., 2].min(1))[:, None]
    d = 1000 * np.linalg.norm(np.stack(ours) - theirs, axis=-1)
    assert np.median(d) < 1.0 and np.percentile(d, 99) < 6.0 and d.max() < 40.0, (np.median(d), d.max())


@pytest.mark.slow
def test_the_cli_refuses_a_pose_with_no_file_to_pose(mini_model_path):
    bad = subprocess.run([sys.executable, "-m", "jaxbody.cli", "reshape", "--model", str(mini_model_path),
                          "height=170cm", "--pose", "t", "--json"], capture_output=True, text=True)
    assert bad.returncode != 0 and "--pose t poses the written body: give -o FILE" in bad.stderr
