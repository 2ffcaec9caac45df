"""Anny meshes from another build: the same triangles but a few quads split along the other diagonal."""

from __future__ import annotations

import json

import numpy as np
import pytest


def _flip_quads(faces: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """``faces`` with n quads (two triangles sharing an edge, at their own positions) split the other way."""
    import trimesh

    rng = np.random.default_rng(seed)
    pairs = trimesh.graph.face_adjacency(faces)
    out, used = faces.copy(), set()
    for i in rng.permutation(len(pairs)):
        a, b = (int(x) for x in pairs[i])
        if a in used or b in used:
            continue
        shared = sorted(set(faces[a]) & set(faces[b]))
        p = int(next(iter(set(faces[a]) - set(shared))))
        q = int(next(iter(set(faces[b]) - set(shared))))
        u, v = shared
        out[a], out[b] = (p, u, q), (q, v, p)
        used |= {a, b}
        if len(used) == 2 * n:
            return out
    raise AssertionError("not enough quads")


@pytest.fixture(scope="module")
def anny():
    from jaxbody.data.faces import topology_faces
    from jaxbody.measurements.loading import load_definition

    return load_definition("anny"), topology_faces("anny")


def test_faces_split_along_the_other_diagonal_are_the_same_topology(anny, mini_model):
    from jaxbody.data.faces import same_up_to_diagonals
    from jaxbody.data.topology import check_body_mesh

    definition, reference = anny
    v = np.asarray(mini_model.template)
    flipped = _flip_quads(reference, 6)
    assert (flipped != reference).any(axis=1).sum() == 12  # 12 triangles differ, as between two Anny builds
    assert same_up_to_diagonals(flipped, reference) and same_up_to_diagonals(reference, flipped)
    check_body_mesh(v, flipped, definition)  # accepted
    assert same_up_to_diagonals(reference[::-1], reference)  # the same triangles in another order


def test_other_face_lists_are_still_refused(anny, mini_model):
    from jaxbody.data.faces import MAX_FLIPPED_SHARE, same_up_to_diagonals
    from jaxbody.data.topology import check_body_mesh

    definition, reference = anny
    v = np.asarray(mini_model.template)
    broken = reference.copy()
    broken[100] = (broken[100][0], broken[5000][1], broken[9000][2])  # one triangle joining far vertices
    assert not same_up_to_diagonals(broken, reference)
    with pytest.raises(ValueError, match="another face list"):
        check_body_mesh(v, broken, definition)
    too_many = _flip_quads(reference, int(MAX_FLIPPED_SHARE * len(reference)) + 10)
    assert not same_up_to_diagonals(too_many, reference)
    renumbered = reference.copy()
    renumbered[:2] = renumbered[[1, 0]][:, ::-1]  # a swap keeps the set: accepted (order does not matter)
    assert same_up_to_diagonals(renumbered, reference)


def test_an_stl_of_another_build_gets_its_vertex_numbering_back(anny, mini_model):
    from jaxbody.data.faces import restore_vertex_order

    _, reference = anny
    v = np.asarray(mini_model.template, np.float64)
    flipped = _flip_quads(reference, 6, seed=3)
    corners = v[flipped].reshape(-1, 3)  # what an STL keeps: each triangle's corners, in face order
    soup_faces = np.arange(len(corners)).reshape(-1, 3)
    out_v, out_f = restore_vertex_order(corners, soup_faces, "anny")
    np.testing.assert_array_equal(out_f, reference)
    np.testing.assert_allclose(out_v, v)


@pytest.mark.slow
def test_a_mesh_of_another_build_is_measured_by_the_cli(mini_model, tmp_path, capsys, anny):
    """``reshape -o`` on a machine whose Anny split some quads the other way, then ``measure``: the values are the
    body's own."""
    from jaxbody import cli
    from jaxbody.data.mesh_io import save_mesh
    from jaxbody.measurements.measure import as_dict, measure

    definition, reference = anny
    v = np.asarray(mini_model.template)
    for suffix in ("obj", "stl"):
        path = tmp_path / f"other_build.{suffix}"
        save_mesh(path, v, _flip_quads(reference, 6, seed=1))
        assert cli.main(["measure", str(path), "--json"]) == 0
        got = json.loads(capsys.readouterr().out)
        want = as_dict(measure(definition, v))
        for k in ("height", "chest", "gluteal_hip"):
            assert abs(got[k] - want[k]) < 0.01, (suffix, k)
