import numpy as np
import pytest
import trimesh

from jaxbody.data.mesh_graph import largest_part, vertex_normals
from jaxbody.inverse.body import population_whitening
from jaxbody.inverse.conform import conform
from jaxbody.inverse.scan import even_subsample


@pytest.fixture(scope="module")
def sphere():
    m = trimesh.creation.icosphere(subdivisions=4, radius=0.15)
    return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)


def surface_points(v, f, n, seed):
    pts, _ = trimesh.sample.sample_surface(trimesh.Trimesh(v, f, process=False), n, seed=seed)
    return np.asarray(pts)


def test_conform_leaves_a_body_on_its_own_scan(sphere):
    v, f = sphere
    moved, used = conform(v, f, surface_points(v, f, 20000, 0))
    assert used.all()
    assert np.abs(moved - v).max() < 1e-4


def test_conform_recovers_an_offset_along_the_normals(sphere):
    v, f = sphere
    n = vertex_normals(v, f)
    assert np.all(np.sum(n * v, axis=1) > 0)  # outward for this sphere
    scan = surface_points(v, f, 20000, 1)
    moved, _ = conform(v - 0.004 * n, f, scan)
    assert np.abs(moved - v).max() < 2e-4
    # Noise averages out over the smooth field.
    noisy = scan + np.random.default_rng(0).normal(size=scan.shape) * 0.002
    moved, _ = conform(v - 0.004 * n, f, noisy)
    assert np.abs(np.linalg.norm(moved, axis=1) - 0.15).mean() < 5e-4


def test_conform_ignores_far_points_and_spreads_over_holes(sphere):
    v, f = sphere
    n = vertex_normals(v, f)
    scan = surface_points(v, f, 20000, 2)
    scan = scan[scan[:, 2] > 0]  # the lower half is not scanned
    outliers = np.random.default_rng(1).normal(size=(500, 3)) * 0.01 + [0, 0, 0.25]
    moved, used = conform(v - 0.003 * n, f, np.concatenate([scan, outliers]))
    assert used[: len(scan)].all() and not used[len(scan):].any()
    top = v[:, 2] > 0.03
    assert np.abs(moved[top] - v[top]).max() < 3e-4
    # Unseen vertices follow smoothly (no vertex moves more than the seen offset).
    assert np.abs(np.linalg.norm(moved, axis=1) - 0.15).max() < 0.0035


def test_main_part_skips_inner_parts(sphere):
    v, f = sphere
    inner = trimesh.creation.icosphere(subdivisions=1, radius=0.02)
    vv = np.concatenate([v, inner.vertices])
    ff = np.concatenate([f, inner.faces + len(v)])
    part = largest_part(ff, len(vv))
    assert part[: len(v)].all() and not part[len(v):].any()
    # Scan points on the inner part do not pull the outer surface in.
    scan = np.concatenate([surface_points(v, f, 20000, 3), surface_points(inner.vertices, inner.faces, 5000, 4)])
    moved, _ = conform(vv, ff, scan)
    assert np.abs(moved[: len(v)] - v).max() < 1e-4
    assert np.abs(moved[len(v):] - vv[len(v):]).max() < 1e-3


def test_even_subsample_evens_out_density():
    rng = np.random.default_rng(0)
    dense = rng.uniform(size=(20000, 3)) * 0.1  # a 10 cm cube, densely sampled
    sparse = rng.uniform(size=(2000, 3)) * [1.0, 1.0, 1.6] + [0.2, 0, 0]
    pts = np.concatenate([dense, sparse])
    sub = even_subsample(pts, 1000, rng)
    assert 900 <= len(sub) <= 1100
    assert {tuple(r) for r in sub} <= {tuple(r) for r in pts}  # a subset, not new points
    in_dense = np.all(sub < 0.1, axis=1).mean()
    assert in_dense < 0.2  # 90 % of the input, a small share of the output
    assert len(even_subsample(pts[:50], 1000, rng)) == 50  # fewer than asked for: all of them


def test_population_whitening_whitens(mini_model):
    from jaxbody.online.maps import features_of

    p = population_whitening(mini_model)
    x = np.asarray(features_of(mini_model, mini_model.train_measurements), np.float64)
    white = (x - x.mean(0)) @ p.T
    np.testing.assert_allclose(np.cov(white, rowvar=False), np.eye(x.shape[1]), atol=1e-2)  # up to its small ridge


def test_conform_raises_when_its_solve_does_not_converge(sphere):
    from jaxbody.errors import ConvergenceError

    v, f = sphere
    n = vertex_normals(v, f)
    with pytest.raises(ConvergenceError, match="conform did not converge") as info:
        conform(v - 0.004 * n, f, surface_points(v, f, 5000, 3), maxiter=1)
    assert info.value.residual > info.value.tolerance
