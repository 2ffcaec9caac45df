import json
import os
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest

from jaxbody.deformation.gradients import deformation_gradients, deformation_gradients_batch, facet_frames
from jaxbody.deformation.vertex_solve import (
    make_solver,
    normal_matrix,
    right_hand_side,
    solve_displacements,
    vertices_from_deformations,
)
from jaxbody.errors import ConvergenceError
from jaxbody.training.facet_maps import fit_facet_maps
from jaxbody.training.selector import rfe_masks

from .conftest import cylinder, icosphere


@pytest.fixture(params=["icosphere", "cylinder", "spring"])
def oracle_mesh(request):
    """The numeric oracles run on meshes the suite builds, and on the SPRING mean mesh where ../shared has it."""
    if request.param == "spring":
        return request.getfixturevalue("spring_mean")
    return icosphere(4) if request.param == "icosphere" else cylinder(n=48, rings=24)


def test_deformation_known_answers(oracle_mesh):
    v, f = oracle_mesh
    v = v.astype(np.float32)
    inv = jnp.linalg.inv(facet_frames(jnp.asarray(v), jnp.asarray(f)))
    q = np.asarray(deformation_gradients(jnp.asarray(v), inv, jnp.asarray(f)))
    np.testing.assert_allclose(q, np.broadcast_to(np.eye(3), q.shape), atol=2e-3)
    # A uniform scale s maps edges by s and the scaled normal by s too: Q = s I.
    a = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]) * 1.2  # rotation by 90 deg, scale 1.2
    q2 = deformation_gradients_batch((v @ a.T)[None], v, f)[0]
    np.testing.assert_allclose(np.median(q2, axis=0), a, atol=2e-3)


def test_cg_matches_sparse_lu(oracle_mesh):
    import scipy.sparse.linalg as spla

    v, f = oracle_mesh
    solver = make_solver(v, f)
    rng = np.random.default_rng(0)
    q = np.eye(3) + 0.05 * rng.normal(size=(len(f), 3, 3))
    rhs = np.asarray(right_hand_side(solver, jnp.asarray(q - np.eye(3), jnp.float32)))
    d, res = solve_displacements(solver, rhs, tol=1e-10, float64=True)
    assert res < 1e-8
    lap, _ = normal_matrix(solver)
    lu = spla.splu(lap)
    ref = lu.solve(rhs.astype(np.float64))
    ref -= ref.mean(0) - np.asarray(d).mean(0)  # same gauge (translation)
    np.testing.assert_allclose(np.asarray(d), ref, atol=1e-7)


def test_float32_residual_reported(oracle_mesh):
    v, f = oracle_mesh
    solver = make_solver(v, f)
    q = np.eye(3) * 1.05 + np.zeros((len(f), 3, 3))
    out, res = vertices_from_deformations(solver, jnp.asarray(q, jnp.float32), tol=1e-6)
    assert 0 < res < 1e-4
    assert isinstance(out, jnp.ndarray) and out.dtype == jnp.float32


def test_vertex_solve_raises_when_it_does_not_converge():
    v, f = icosphere(4)
    solver = make_solver(v, f)
    q = np.eye(3) + 0.05 * np.random.default_rng(1).normal(size=(len(f), 3, 3))
    rhs = right_hand_side(solver, jnp.asarray(q - np.eye(3), jnp.float32))
    with pytest.raises(ConvergenceError, match="vertex solve did not converge") as info:
        solve_displacements(solver, rhs, maxiter=2)
    assert info.value.solve == "vertex solve" and info.value.residual > info.value.tolerance
    _, res = solve_displacements(solver, rhs, maxiter=2, throw=False)  # reported, not raised
    assert res == pytest.approx(info.value.residual, rel=1e-5)
    for float64 in (False, True):  # one return type whatever the precision
        d, _ = solve_displacements(solver, rhs, float64=float64)
        assert isinstance(d, jnp.ndarray) and d.dtype == jnp.float32


def test_collapse_raises_when_it_does_not_converge():
    from jaxbody.training.collapse import collapse

    v, f = icosphere(3)
    solver = make_solver(v, f)
    rng = np.random.default_rng(2)
    w = 0.01 * rng.normal(size=(len(f), 3, 9)).astype(np.float32)
    q0 = (np.eye(3).reshape(1, 9) + 0.01 * rng.normal(size=(len(f), 9))).astype(np.float32)
    with pytest.raises(ConvergenceError, match="vertex solve"):
        collapse(solver, w, q0, direct=False, maxiter=3)
    basis = collapse(solver, w, q0)
    assert basis.shape == (len(v), 3, 4) and basis.dtype == np.float32


def test_direct_solve_raises_on_a_singular_system():
    """A vertex no face uses makes the system singular: the sparse LU's failure is a ConvergenceError too."""
    from jaxbody.deformation.vertex_solve import solve_displacements_direct

    v, f = icosphere(2)
    solver = make_solver(np.concatenate([v, [[5.0, 5.0, 5.0]]]), f)
    with pytest.raises(ConvergenceError, match="vertex solve did not converge"):
        solve_displacements_direct(solver, jnp.ones((len(v) + 1, 3)) * 0.01)


@pytest.mark.parametrize("mesh", ["icosphere", "cylinder"])
def test_direct_collapse_equals_the_cg_path(mesh):
    """The sparse-LU collapse gives the float64 CG's basis (within 0.01 mm for unit features), and a solution of
    the same gauge."""
    from jaxbody.deformation.vertex_solve import solve_displacements_direct
    from jaxbody.training.collapse import collapse

    v, f = icosphere(4) if mesh == "icosphere" else cylinder(n=48, rings=24)
    solver = make_solver(v, f)
    rng = np.random.default_rng(5)
    w = 0.02 * rng.normal(size=(len(f), 19, 9)).astype(np.float32)
    q0 = (np.eye(3).reshape(1, 9) + 0.02 * rng.normal(size=(len(f), 9))).astype(np.float32)
    direct, cg = collapse(solver, w, q0), collapse(solver, w, q0, direct=False)
    assert np.abs(direct - cg).max() * 1000 < 0.01
    rhs = right_hand_side(solver, jnp.asarray(rng.normal(size=(2, len(f), 3, 3)) * 0.05, jnp.float32))
    d, res = solve_displacements_direct(solver, rhs)
    assert res < 1e-6 and abs(float(jnp.mean(d))) < 1e-9 and d.dtype == jnp.float32


def test_round_trip_on_a_built_mesh():
    """Deformation gradients of a deformed icosphere, solved back to vertices, give the deformed mesh."""
    v, f = icosphere(4)
    target = v * [1.3, 0.8, 1.1]
    target[:, 0] += 0.2 * target[:, 2] ** 2  # a bend: not one affine map
    solver = make_solver(v, f)
    q = deformation_gradients_batch(target[None], v, f)[0]
    out, res = vertices_from_deformations(solver, jnp.asarray(q), tol=1e-10, float64=True)
    out = np.asarray(out) + (target.mean(0) - np.asarray(out).mean(0))
    assert res < 1e-6 and np.abs(out - target).max() < 1e-5


@pytest.mark.slow
def test_round_trip_training_bodies(mini_female):
    t = mini_female.mean_vertices()
    solver = make_solver(t, mini_female.faces)
    q = deformation_gradients_batch(mini_female.vertices[:4], t, mini_female.faces)
    rhs = right_hand_side(solver, jnp.asarray(q) - jnp.eye(3))
    d, res = solve_displacements(solver, rhs, tol=1e-6)
    d = np.asarray(d).reshape(len(t), 4, 3).transpose(1, 0, 2)
    for i in range(4):
        rebuilt = t + d[i]
        rebuilt += mini_female.vertices[i].mean(0) - rebuilt.mean(0)
        rms = np.sqrt(((rebuilt - mini_female.vertices[i]) ** 2).sum(1).mean()) * 1000
        assert rms < 0.1, rms


def test_rfe_matches_sklearn():
    from sklearn.feature_selection import RFE
    from sklearn.linear_model import LinearRegression

    rng = np.random.default_rng(1)
    x = rng.normal(size=(150, 19)) @ rng.normal(size=(19, 19)) + rng.normal(size=(150, 19))
    y = x @ rng.normal(size=(19, 250)) * rng.uniform(0, 1, size=(1, 250)) + rng.normal(size=(150, 250))
    masks = rfe_masks(x, y, k=9)
    xs = (x - x.mean(0)) / x.std(0)
    for f in range(250):
        ref = RFE(LinearRegression(), n_features_to_select=9).fit(xs, y[:, f]).support_
        np.testing.assert_array_equal(masks[f], ref, err_msg=f"facet {f}")
    assert (masks.sum(1) == 9).all()
    with pytest.raises(ValueError, match="k must be"):
        rfe_masks(x, y, k=0)


def test_rfe_ranking_and_multi_target_match_sklearn():
    from sklearn.feature_selection import RFE
    from sklearn.linear_model import LinearRegression

    from jaxbody.training.selector import rfe_ranking

    rng = np.random.default_rng(7)
    x = rng.normal(size=(120, 19)) @ rng.normal(size=(19, 19)) + rng.normal(size=(120, 19))
    y = (x @ rng.normal(size=(19, 40 * 3)) + rng.normal(size=(120, 40 * 3))).reshape(120, 40, 3)
    xs = (x - x.mean(0)) / x.std(0)
    rank = rfe_ranking(x, y[:, :, 0], k=1)  # the whole elimination order of one target
    multi = rfe_ranking(x, y, k=5)  # three targets per facet
    for f in range(40):
        ref = RFE(LinearRegression(), n_features_to_select=1).fit(xs, y[:, f, 0]).ranking_
        np.testing.assert_array_equal(rank[f], ref, err_msg=f"facet {f}")
        ref = RFE(LinearRegression(), n_features_to_select=5).fit(xs, y[:, f]).ranking_
        np.testing.assert_array_equal(multi[f], ref, err_msg=f"facet {f}, 3 targets")
    assert (np.sort(rank, axis=1) == np.arange(1, 20)).all()


def test_facet_maps_match_lstsq():
    rng = np.random.default_rng(2)
    n, d, f = 80, 19, 30
    x = rng.normal(size=(n, d))
    x = (x - x.mean(0)) / x.std(0)
    q = rng.normal(size=(n, f, 3, 3))
    masks = rng.uniform(size=(f, d)) < 0.5
    w, q0 = fit_facet_maps(x, q, masks)
    for i in range(f):
        sel = np.nonzero(masks[i])[0]
        design = np.column_stack([x[:, sel], np.ones(n)])
        coef, *_ = np.linalg.lstsq(design, q[:, i].reshape(n, 9), rcond=None)
        np.testing.assert_allclose(w[i, sel], coef[:-1], atol=1e-4)
        np.testing.assert_allclose(w[i, ~masks[i]], 0, atol=1e-7)
        np.testing.assert_allclose(q0[i], coef[-1], atol=1e-4)


def test_downdated_solves_equal_fresh_masked_solves():
    """The per-facet inverses restricted by downdates give the fresh masked (ridge) solves: maps and RFE alike."""
    import jax
    import jax.numpy as jnp

    from jaxbody.precision import float64
    from jaxbody.training.selector import downdate, masked_least_squares

    rng = np.random.default_rng(4)
    n, d, f = 200, 19, 25
    x = rng.normal(size=(n, d)) @ (np.eye(d) + 0.4 * rng.normal(size=(d, d)))  # correlated, as measurements are
    x = (x - x.mean(0)) / x.std(0)
    q = rng.normal(size=(n, f, 3, 3))
    masks = rng.uniform(size=(f, d)) < 0.6
    masks[0] = False  # a facet bound to no feature: Q0 only
    for ridge in (0.0, 0.3):
        w, _ = fit_facet_maps(x, q, masks, ridge=ridge)
        full, _ = fit_facet_maps(x, q, np.ones_like(masks), ridge=ridge)
        gram = x.T @ x / n
        # X^T Q as fit_facet_maps forms it (float32 products), so that only the solves are compared.
        cross = np.einsum("nd,nfk->fdk", x.astype(np.float32), q.reshape(n, f, 9).astype(np.float32),
                          optimize=True).astype(np.float64) / n
        with float64():
            ref = np.asarray(jax.vmap(masked_least_squares, in_axes=(None, 0, 0, None))(
                jnp.asarray(gram), jnp.asarray(cross), jnp.asarray(masks), ridge))
            ref_full = np.asarray(jax.vmap(masked_least_squares, in_axes=(None, 0, 0, None))(
                jnp.asarray(gram), jnp.asarray(cross), jnp.ones((f, d), bool), ridge))
        np.testing.assert_allclose(w, ref, rtol=1e-4, atol=1e-5)  # float32 X^T Q, conditioning ~1e3
        np.testing.assert_allclose(full, ref_full, rtol=1e-4, atol=1e-5)
        assert np.all(w[0] == 0)
    g = x.T @ x
    inv = np.linalg.inv(g)
    with float64():
        for j in (0, 7, 18):
            keep = np.arange(d) != j
            got = np.asarray(downdate(jnp.asarray(inv), j))
            np.testing.assert_allclose(got[np.ix_(keep, keep)], np.linalg.inv(g[np.ix_(keep, keep)]), rtol=1e-9,
                                       atol=1e-12)
            assert np.all(got[j] == 0) and np.all(got[:, j] == 0)


def test_global_pair_equals_the_two_fits():
    from jaxbody.training.global_map import fit_global, fit_global_pair

    rng = np.random.default_rng(9)
    x = rng.normal(size=(50, 19))
    x = (x - x.mean(0)) / x.std(0)
    q = (np.eye(3) + 0.1 * rng.normal(size=(50, 40, 3, 3))).astype(np.float32)
    q[:, 3] = np.eye(3)  # a facet that never changes: its entries keep scale 1
    standardized, raw = fit_global_pair(x, q, 6)
    for got, want in zip((standardized, raw), (fit_global(x, q, 6, standardize=True),
                                              fit_global(x, q, 6, standardize=False))):
        for a, b in zip(got, want):
            np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)


def test_determinants_in_closed_form():
    from jaxbody.deformation.gradients import deformation_gradients_batch, determinants

    rng = np.random.default_rng(10)
    m = rng.normal(size=(200, 3, 3))
    np.testing.assert_allclose(determinants(m), np.linalg.det(m), rtol=1e-10, atol=1e-12)
    v, f = icosphere(2)
    bodies = (v[None] * rng.uniform(0.9, 1.1, (5, 1, 3))).astype(np.float32)
    q, det = deformation_gradients_batch(bodies, v, f, with_determinants=True)
    np.testing.assert_allclose(det, np.linalg.det(q.astype(np.float64)), rtol=1e-5)
    np.testing.assert_allclose(q, deformation_gradients_batch(bodies, v, f), rtol=0, atol=0)


def test_global_baseline_matches_sklearn_pca():
    from sklearn.decomposition import PCA

    from jaxbody.training.global_map import fit_global

    rng = np.random.default_rng(3)
    n, f, d = 60, 40, 19
    x = rng.normal(size=(n, d))
    q = (x @ rng.normal(size=(d, f * 9)) + 0.1 * rng.normal(size=(n, f * 9))).reshape(n, f, 3, 3)
    w, q0 = fit_global(x, q, n_components=5, standardize=False)
    pca = PCA(5).fit(q.reshape(n, -1))
    scores = pca.transform(q.reshape(n, -1))
    design = np.column_stack([x, np.ones(n)])
    coef, *_ = np.linalg.lstsq(design, scores, rcond=None)
    expect = (design @ coef) @ pca.components_ + pca.mean_
    got = (x @ w.transpose(1, 0, 2).reshape(d, -1) + q0.reshape(-1))
    np.testing.assert_allclose(got, expect, atol=1e-3)


def test_standardized_global_baseline_matches_sklearn():
    """The release's global map: StandardScaler, then PCA, then a linear map to the PCA scores."""
    from sklearn.decomposition import PCA
    from sklearn.preprocessing import StandardScaler

    from jaxbody.training.global_map import fit_global

    rng = np.random.default_rng(4)
    n, f, d = 80, 30, 19
    x = rng.normal(size=(n, d))
    scales = np.exp(rng.normal(size=f * 9) * 2)  # entries of very different spread: standardizing matters
    q = ((x @ rng.normal(size=(d, f * 9)) + 0.1 * rng.normal(size=(n, f * 9))) * scales).reshape(n, f, 3, 3)
    w, q0 = fit_global(x, q, n_components=6, standardize=True)
    flat = q.reshape(n, -1)
    scaler = StandardScaler().fit(flat)
    pca = PCA(6).fit(scaler.transform(flat))
    scores = pca.transform(scaler.transform(flat))
    design = np.column_stack([x, np.ones(n)])
    coef, *_ = np.linalg.lstsq(design, scores, rcond=None)
    expect = scaler.inverse_transform(pca.inverse_transform(design @ coef))
    got = x @ w.transpose(1, 0, 2).reshape(d, -1) + q0.reshape(-1)
    np.testing.assert_allclose(got / scales, expect / scales, atol=2e-3)
    raw_w, _ = fit_global(x, q, n_components=6, standardize=False)
    assert not np.allclose(raw_w, w, atol=1e-3)  # the two constructions differ


def test_union_rule_on_a_hand_made_mesh():
    from jaxbody.training.body_parts import facet_parts, union_masks

    # Two triangles over four vertices: vertex parts 0, 0, 1 and 2.
    faces = np.array([[0, 1, 2], [1, 3, 2]])
    vertex_part = np.array([0, 0, 1, 2])
    table = np.zeros((16, 19), bool)
    table[0, [0, 1]] = True  # part 0: weight, height
    table[1, [3]] = True  # part 1: chest
    table[2, [5, 1]] = True  # part 2: gluteal hip, height
    masks = union_masks(vertex_part, faces, table)
    assert masks[0].tolist() == [i in (0, 1, 3) for i in range(19)]
    assert masks[1].tolist() == [i in (0, 1, 3, 5) for i in range(19)]
    assert facet_parts(vertex_part, faces).tolist() == [0, 0]  # majority: the first corner on a three-way tie


def test_shipped_bindings_are_the_releases(spring_dir):
    import importlib.util
    from pathlib import Path

    from jaxbody.training.body_parts import PART_NAMES, part_config

    spec = importlib.util.spec_from_file_location(
        "derive", Path(__file__).resolve().parents[1] / "tools" / "derive_release_bindings.py")
    derive = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(derive)
    cfg = part_config()
    release = derive.release_bindings(spring_dir / "part_bindings.csv", cfg["spring_colours"])
    for kind in PART_NAMES:
        assert sorted(cfg["parts"][kind]["measurements"]) == sorted(release[kind]), kind


def test_spring_parts_on_spring_topology(spring_dir, spring_mean):
    from jaxbody.training.body_parts import spring_facet_parts, spring_vertex_parts, union_masks

    _, f = spring_mean
    parts = spring_facet_parts(spring_dir / "body_part.obj", f)
    assert sorted(np.unique(parts)) == list(range(16))
    masks = union_masks(spring_vertex_parts(spring_dir / "body_part.obj"), f)
    assert masks.shape == (25000, 19) and masks.any(1).all()
    # The release binds height on the torso and limbs but not on the hands and feet.
    gluteal = masks[:, 5]
    assert 0.05 < gluteal.mean() < 0.6


def test_part_config_errors(tmp_path):
    from jaxbody.training.body_parts import part_config

    bad = tmp_path / "p.toml"
    bad.write_text("".join(f'[parts.{k}]\nmeasurements = ["height"]\n' for k in
                           ("chest", "abdomen", "hip", "upper_arm", "forearm", "hand", "thigh", "calf", "foot"))
                   + '[parts.head]\nmeasurements = ["hat_size"]\n')
    with pytest.raises(ValueError, match="hat_size"):
        part_config(bad)
    bad.write_text('[parts.head]\nmeasurements = ["height"]\n')
    with pytest.raises(ValueError, match="no binding for the parts"):
        part_config(bad)
    with pytest.raises(FileNotFoundError):
        part_config(tmp_path / "none.toml")


@pytest.mark.slow
def test_anny_parts(mini_female):
    from jaxbody.data.synth import anny_model
    from jaxbody.training.body_parts import anny_facet_parts

    m = anny_model()
    parts = anny_facet_parts(mini_female.faces, list(m.bone_labels), m.vertex_bone_indices.numpy(),
                             m.vertex_bone_weights.numpy())
    assert sorted(np.unique(parts)) == list(range(16))


@pytest.mark.slow
def test_collapsed_equals_reference(mini_model):
    from jaxbody.online.maps import features_of, reshape_vertices
    from jaxbody.online.reshape import reshape_vertices_reference

    x = features_of(mini_model, mini_model.test_measurements[0])
    for method in ("local_all", "rfe", "spring", "global", "global_raw"):
        a = np.asarray(reshape_vertices(mini_model, x, method))
        b = reshape_vertices_reference(mini_model, np.asarray(x), method)
        assert np.abs(a - b).max() * 1000 < 0.01, method


@pytest.mark.slow
def test_model_file_round_trip_and_errors(mini_model_path, tmp_path):
    from jaxbody.errors import FileFormatError
    from jaxbody.model.file import FORMAT_VERSION, load_model

    m = load_model(mini_model_path)
    assert m.sex == "female" and m.masks.shape == (27420, 19) and (np.asarray(m.masks).sum(1) == 9).all()
    assert m.methods["rfe"].basis.shape == (13718, 3, 20)
    assert len(m.test_ids) == 4 and m.train_measurements.shape == (36, 19)
    assert m.residual_modes.shape == (35, 13718, 3)  # 36 training bodies span 35 residual directions
    assert load_model(mini_model_path, sex="female").dataset_hash == m.dataset_hash
    with pytest.raises(ValueError, match="not male"):
        load_model(mini_model_path, sex="male")
    data = mini_model_path.read_bytes()
    trunc = tmp_path / "t.npz"
    trunc.write_bytes(data[: len(data) // 3])
    with pytest.raises(ValueError, match="truncated or corrupt"):
        load_model(trunc)
    with np.load(mini_model_path) as z:
        header = json.loads(str(z["header"]))
        arrays = {k: z[k] for k in z.files if k != "header"}
    arrays["template"] = arrays["template"] + 1e-3
    np.savez(tmp_path / "c.npz", header=np.array(json.dumps(header)), **arrays)
    with pytest.raises(ValueError, match="checksum"):
        load_model(tmp_path / "c.npz")
    header["format_version"] = 0
    np.savez(tmp_path / "v.npz", header=np.array(json.dumps(header)), **arrays)
    with pytest.raises(FileFormatError, match="format version 0"):
        load_model(tmp_path / "v.npz")
    arrays["template"] = arrays["template"] - 1e-3
    header["format_version"] = FORMAT_VERSION
    # An edited header (another sex, another density) fails the checksum, which covers it.
    for edit in (dict(sex="male"), dict(definition=dict(header["definition"], density=1.0))):
        np.savez(tmp_path / "h.npz", header=np.array(json.dumps(dict(header, **edit))), **arrays)
        with pytest.raises(FileFormatError, match="checksum"):
            load_model(tmp_path / "h.npz")
    # With the checksum recomputed, every field is still checked: NaN, shapes, missing arrays, header types.
    from jaxbody.data.container import digest

    def forged(name, **changes):
        a = {k: v for k, v in {**arrays, **changes}.items() if v is not None}
        h = dict(header, sha256=None)
        h["sha256"] = digest(a, h)
        np.savez(tmp_path / name, header=np.array(json.dumps(h)), **a)
        return tmp_path / name

    bad_basis = arrays["rfe.basis"].copy()
    bad_basis[0, 0, 0] = np.nan
    with pytest.raises(FileFormatError, match="NaN"):
        load_model(forged("nan.npz", **{"rfe.basis": bad_basis}))
    with pytest.raises(FileFormatError, match="missing arrays"):
        load_model(forged("missing.npz", residual_modes=None))
    with pytest.raises(FileFormatError, match="shape"):
        load_model(forged("shape.npz", masks=arrays["masks"][:10]))
    np.savez(tmp_path / "list.npz", header=np.array(json.dumps([1, 2])), **arrays)
    with pytest.raises(FileFormatError, match="JSON object"):
        load_model(tmp_path / "list.npz")
    with pytest.raises(TypeError, match="file path"):
        load_model(123)


def test_default_model_missing(tmp_path, monkeypatch):
    """An empty cache falls back to the model the package ships; with neither, a FileNotFoundError that says
    what to run."""
    from jaxbody.model import file

    monkeypatch.setenv("JAXBODY_CACHE", str(tmp_path))
    assert file.model_path("male") == file.shipped_model_path("male") or not file.shipped_model_path("male").exists()
    monkeypatch.setattr(file, "shipped_model_path", lambda sex: tmp_path / f"none-{sex}.npz")
    with pytest.raises(FileNotFoundError, match="jaxbody train"):
        file.load_model()


_SHARD_SCRIPT = """
import numpy as np, jax
from jaxbody.training.selector import rfe_masks
from jaxbody.training.facet_maps import fit_facet_maps
rng = np.random.default_rng(5)
x = rng.normal(size=(60, 19)); x = (x - x.mean(0)) / x.std(0)
q = rng.normal(size=(60, 103, 3, 3)).astype(np.float32)
m = rfe_masks(x, np.linalg.det(q), 9)
w, q0 = fit_facet_maps(x, q, m)
np.savez({out!r}, m=m, w=w, q0=q0, n=len(jax.devices()))
"""


@pytest.mark.slow
def test_sharded_training_matches_single_device(tmp_path):
    results = {}
    for n in (1, 4):
        out = tmp_path / f"r{n}.npz"
        env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={n}", JAX_PLATFORMS="cpu")
        subprocess.run([sys.executable, "-c", _SHARD_SCRIPT.format(out=str(out))], env=env, check=True)
        results[n] = np.load(out)
    assert int(results[4]["n"]) == 4 and int(results[1]["n"]) == 1
    np.testing.assert_array_equal(results[1]["m"], results[4]["m"])
    np.testing.assert_allclose(results[1]["w"], results[4]["w"], atol=1e-5)
    np.testing.assert_allclose(results[1]["q0"], results[4]["q0"], atol=1e-5)
