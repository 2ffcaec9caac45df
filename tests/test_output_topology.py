"""Bodies written on the SPRING release's topology (jaxbody.data.output_topology, Body.mesh, --topology)."""

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from jaxbody.data.output_topology import on_topology, spring_faces

DATA = Path(__file__).parent / "data"


def test_the_shipped_triangles_are_a_whole_consistent_spring_surface():
    f = spring_faces()
    assert f.shape == (25000, 3) and f.dtype == np.int32
    assert np.array_equal(np.unique(f), np.arange(12500))  # every vertex on a triangle
    mesh = trimesh.Trimesh(np.random.default_rng(0).normal(size=(12500, 3)), f, process=False)
    assert mesh.is_winding_consistent


def test_the_shipped_triangles_are_the_releases(spring_dir):
    from jaxbody.data.mesh_io import read_obj

    for sex in ("female", "male"):
        assert np.array_equal(read_obj(spring_dir / f"{sex}_mean.obj")[1], spring_faces())


def test_the_registered_mean_is_carried_back_onto_the_releases_mean(spring_dir):
    """A known answer: the correspondence's conformed layer hangs SPRING's mean from its registered Anny body
    (tests/data/spring_mean_on_anny.npz), so carrying that body gives the release's vertices back wherever the
    layer has the whole share (all but the arms); the arms hang from another registration."""
    from jaxbody.data.mesh_io import read_obj
    from jaxbody.data.output_topology import SPRING_CORRESPONDENCE
    from jaxbody.data.retopology import carry_bodies, read_correspondence

    registered = np.load(DATA / "spring_mean_on_anny.npz")["vertices"].astype(np.float32)
    corr = read_correspondence(SPRING_CORRESPONDENCE)
    back = np.asarray(carry_bodies(corr, registered))
    release = read_obj(spring_dir / "female_mean.obj")[0]
    whole = np.asarray(corr.shares)[0] > 0.999
    assert whole.sum() > 8000
    assert np.linalg.norm(back - release, axis=1)[whole].max() < 1e-4  # metres: 0.1 mm


def test_a_body_on_spring_topology_is_the_same_body(mini_model):
    body = mini_model.reshape({"height": 1650.0, "weight": 60.0})
    v, f = body.mesh("spring")
    assert v.shape == (12500, 3) and f.shape == (25000, 3) and v.dtype == np.float32
    assert abs(v[:, 2].min()) < 1e-6  # on the floor, as every written body
    own = trimesh.Trimesh(body.vertices, body.faces, process=False)
    carried = trimesh.Trimesh(v, f, process=False)
    assert abs(np.ptp(v[:, 2]) - np.ptp(body.vertices[:, 2])) < 0.006  # SPRING's crown and soles: a few mm in
    assert abs(carried.volume / own.volume - 1) < 0.03
    # SPRING's vertices lie on (or within millimetres of) the Anny body's surface: each sampled vertex's exact
    # distance to every Anny triangle (trimesh's point-triangle distance); the arms hang from the unconformed
    # registration (tools/derive_spring_correspondence.py), up to centimetres off.
    from trimesh.triangles import closest_point

    from jaxbody.data.output_topology import SPRING_CORRESPONDENCE
    from jaxbody.data.retopology import read_correspondence

    every = np.arange(0, 12500, 125)
    triangles, points = np.asarray(body.vertices, np.float64)[body.faces], v[every].astype(np.float64)
    pairs = np.repeat(points, len(triangles), axis=0)
    near = closest_point(np.tile(triangles, (len(points), 1, 1)), pairs)
    gap = np.linalg.norm(near - pairs, axis=1).reshape(len(points), -1).min(axis=1)
    corr = read_correspondence(SPRING_CORRESPONDENCE)
    conformed = np.asarray(corr.shares)[0][every] > 0.999
    offset = np.linalg.norm(np.asarray(corr.offsets)[0][every], axis=1)
    assert np.median(gap) < 0.002, np.median(gap)
    # A vertex hangs its offset away from its foot, which lies on an Anny triangle: no farther from the surface
    # (the largest are SPRING's toes, which reach 3 cm past Anny's).
    from jaxbody.data.retopology import carry_bodies

    set_down = float(np.asarray(carry_bodies(corr, np.asarray(body.vertices, np.float32)))[:, 2].min())
    assert 0 <= set_down < 0.01  # SPRING's soles: a few millimetres above Anny's lowest vertex
    assert (gap[conformed] <= offset[conformed] + set_down + 1e-5).all() and gap.max() < 0.05, gap.max()
    same_v, same_f = body.mesh("anny")
    assert np.array_equal(same_v, np.asarray(body.vertices, np.float32)) and same_f is body.faces


def test_a_batch_is_carried_at_once_and_bad_requests_are_refused(mini_model):
    bodies = mini_model.reshape({"height": [1600.0, 1700.0], "weight": [55.0, 70.0]})
    v, _ = bodies.mesh("spring")
    assert v.shape == (2, 12500, 3)
    np.testing.assert_allclose(v[1], bodies.mesh("spring")[0][1], atol=1e-6)
    with pytest.raises(ValueError, match="unknown topology 'smpl': use one of anny, spring"):
        bodies.mesh("smpl")
    with pytest.raises(ValueError, match="body of 100 vertices cannot be written on SPRING's topology"):
        on_topology(np.zeros((100, 3)), np.zeros((10, 3), int), "spring")


def test_a_batch_larger_than_a_chunk_is_carried_in_chunks_to_the_same_bodies(mini_model, monkeypatch):
    import jaxbody.data.output_topology as ot

    v = np.asarray(mini_model.reshape({"height": [1550.0, 1650.0, 1750.0], "weight": [50.0, 65.0, 80.0]}).vertices)
    whole, faces = on_topology(v, mini_model.faces, "spring")
    monkeypatch.setattr(ot, "CHUNK", 2)  # three bodies: a chunk of two and one of one
    chunked, _ = on_topology(v, mini_model.faces, "spring")
    np.testing.assert_allclose(chunked, whole, atol=1e-6)
    grid, _ = on_topology(np.stack([v[:2], v[1:]]), mini_model.faces, "spring")  # (2, 2, V, 3): shape kept
    assert grid.shape == (2, 2, 12500, 3) and faces.shape == (25000, 3)
    np.testing.assert_allclose(grid[1, 1], whole[2], atol=1e-6)


def test_the_command_line_writes_the_spring_mesh(mini_model_path, tmp_path, capsys):
    from jaxbody.cli import main
    from jaxbody.data.mesh_io import load_mesh

    out = tmp_path / "b.obj"
    assert main(["reshape", "--model", str(mini_model_path), "height=165cm", "weight=60kg", "--topology", "spring",
                 "-o", str(out), "--json"]) == 0
    said = json.loads(capsys.readouterr().out)
    v, f = load_mesh(out)
    assert v.shape == (12500, 3) and f.shape == (25000, 3) and said["topology"] == "spring"
    assert abs(said["measured"]["height"] - 1650.0) < 0.5  # the measurements are the Anny body's
