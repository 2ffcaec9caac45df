"""Scan kinds (jaxbody.evaluation.scans), the fit's closed-form Jacobian, placement, arm prior and uncertainty."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial import cKDTree

from jaxbody.errors import ScanError
from jaxbody.evaluation.scans import ANKLE, CHIN, KINDS, SMALL_SHARE, depth_view, scan_body
from jaxbody.inverse.scan import surface_points
from jaxbody.inverse.uncertainty import calibration, measurement_std
from jaxbody.measurements import MEASUREMENT_NAMES
from tests.conftest import icosphere


@pytest.fixture(scope="module")
def body(mini_model):
    from jaxbody.evaluation.experiments import test_split
    from tests.conftest import quick_dataset

    v = test_split(mini_model, quick_dataset("female")).vertices[0].astype(np.float64)
    return mini_model, v


def _unmoved(scan):
    return (scan["points"] - scan["translation"]) @ scan["rotation"]  # R^T (p - t), row-wise


def test_every_kind_crops_what_it_says(body):
    model, v = body
    faces, shares = np.asarray(model.faces), np.asarray(model.arm_shares)
    rng = np.random.default_rng(0)
    from trimesh.triangles import closest_point

    triangles = np.asarray(v, np.float64)[faces]

    def off_surface(points):
        """Each point's exact distance to the surface: against every triangle (trimesh's point-triangle distance)."""
        pairs = np.repeat(points, len(triangles), axis=0)
        near = closest_point(np.tile(triangles, (len(points), 1, 1)), pairs)
        return np.linalg.norm(near - pairs, axis=1).reshape(len(points), -1).min(axis=1)

    height = np.ptp(v[:, 2])
    for kind in KINDS:
        scan = scan_body(v, faces, kind, rng, arm_shares=shares, n=8000, noise_mm=0.0)
        p = _unmoved(scan)
        assert np.allclose(scan["rotation"] @ scan["rotation"].T, np.eye(3))
        assert np.linalg.det(scan["rotation"]) == pytest.approx(1.0)
        # Every noiseless point lies on the body's surface once the scan's motion is undone, to float32 precision
        assert off_surface(p[:: len(p) // 40]).max() < 1e-4, kind  # 0.1 mm: float32 points
        if kind == "whole":
            assert scan["share"] == 1.0 and len(p) == 8000
        if kind == "back half removed":
            middle = np.median(surface_points(v, faces, 20000, np.random.default_rng(1))[:, 1])
            assert abs(scan["share"] - 0.5) < 0.01 and p[:, 1].max() < middle + 0.005  # the front (-y) half
        if kind == "arms removed":
            arm = v[shares.max(0) > 0.999]
            assert cKDTree(p).query(arm)[0].min() > 0.005
        if kind == "head and feet removed":
            z = p[:, 2] - v[:, 2].min()
            assert z.max() <= CHIN * height + 1e-9 and z.min() >= ANKLE * height - 1e-9
        if kind in ("small share", "small share, mesh"):
            assert abs(scan["share"] - SMALL_SHARE) < 0.03, (kind, scan["share"])
        if kind == "small share, mesh":
            assert scan["faces"].max() < len(p) and scan["faces"].min() >= 0
        else:
            assert scan["faces"] is None
        if kind in ("single view", "two views"):
            assert 0.15 < scan["share"] < (0.7 if kind == "single view" else 0.98)
    with pytest.raises(ValueError, match="unknown scan kind 'laser'.*whole"):
        scan_body(v, faces, "laser", rng, arm_shares=shares)


def test_depth_view_sees_the_near_half_of_a_sphere():
    v, f = icosphere(subdivisions=4, radius=0.3)
    v = v + [0.0, 0.0, 1.0]
    seen = depth_view(v, f, np.array([2.5, 0.0, 1.0]), np.random.default_rng(0), density=100_000)
    assert seen[:, 0].min() > -0.02  # nothing behind the sphere's silhouette
    # A sphere seen from 2.5 m: the visible cap reaches within ~7 degrees of the silhouette.
    assert seen[:, 0].max() > 0.29 and np.abs(seen[:, 1]).max() > 0.28
    # One point per pixel: the near cap is sampled at about the pixel pitch, not the sample's density.
    assert len(seen) < 0.5 * 100_000


def test_surface_points_are_uniform_and_checked():
    v, f = icosphere(subdivisions=3, radius=1.0)
    v = v - [0.0, 0.0, 1.0]  # centred at the origin
    p = surface_points(v, f, 20000, np.random.default_rng(1))
    assert np.allclose(np.linalg.norm(p, axis=1), 1.0, atol=0.02)
    assert np.abs(p.mean(0)).max() < 0.03  # no side favoured
    with pytest.raises(ScanError, match="index its"):
        surface_points(v, f + len(v), 10, np.random.default_rng(0))
    with pytest.raises(ScanError, match="integer"):
        surface_points(v, f.astype(float), 10, np.random.default_rng(0))
    with pytest.raises(ScanError, match="no area"):
        surface_points(np.zeros((3, 3)), np.array([[0, 1, 2]]), 10, np.random.default_rng(0))


def _plain_residuals(sk, paired, points, normals, weights, whitening, prior, pose_prior):
    """The residual written directly (no closed form): what Optimistix would differentiate by itself."""
    from jaxbody.deformation.articulation import rotation_matrix
    from jaxbody.inverse.body import rows_body
    from jaxbody.inverse.residual import POINT_WEIGHT, TILT_PRIOR
    from jaxbody.inverse.skeleton import blend

    rows, skin_index, skin_weights, joint_rows = paired

    def residuals(y):
        w, t, x, z, theta = y
        a = blend(sk, skin_index, skin_weights, rows_body(rows, x, z), rows_body(joint_rows, x, z), theta)
        d = points @ rotation_matrix(w).T + t - a
        r = weights * jnp.concatenate([jnp.sum(d * normals, axis=1), POINT_WEIGHT * d.ravel()])
        return jnp.concatenate([r, prior * (whitening @ x), prior * z, TILT_PRIOR * w[:2],
                                jnp.repeat(pose_prior, 3) * theta.ravel()])

    return residuals


@pytest.mark.parametrize("kind", ["anny", "limbs"])
def test_closed_form_jacobian_matches_autodiff(mini_model, kind):
    from jaxbody.inverse.body import joint_rows, paired, population_whitening
    from jaxbody.inverse.residual import make_residuals
    from jaxbody.inverse.skeleton import anny_skeleton, limb_skeleton

    model = mini_model
    sk = anny_skeleton() if kind == "anny" else limb_skeleton(model.arm_shares, model.shoulder_rings,
                                                                model.leg_shares, model.hip_rings)
    n_bones = len(sk.names)
    assert n_bones == (8 if kind == "anny" else 4)
    rng = np.random.default_rng(3)
    arm = np.flatnonzero(np.asarray(model.arm_shares).max(0) > 0.3)
    leg = np.flatnonzero(np.asarray(model.leg_shares).max(0) > 0.3)
    idx = np.concatenate([rng.choice(model.n_vertices, 150), rng.choice(arm, 30), rng.choice(leg, 20)])  # limbs too
    pair = paired(model, "rfe", idx, sk, joint_rows(model, "rfe", sk))
    assert pair[1].shape[0] == 200 and pair[3][1].shape == (len(sk.parents), 3)
    points = jnp.asarray(rng.normal(size=(200, 3)) * 0.3, jnp.float32)
    normals = rng.normal(size=(200, 3))
    normals = jnp.asarray(normals / np.linalg.norm(normals, axis=1, keepdims=True), jnp.float32)
    weights = jnp.asarray(rng.uniform(0.2, 1.0, 800), jnp.float32)
    whitening = jnp.asarray(population_whitening(model), jnp.float32)
    pose = jnp.asarray(rng.uniform(0.02, 2.0, n_bones), jnp.float32)
    args = (sk, pair, points, normals, weights, whitening, jnp.float32(0.03), pose)
    k = model.residual_modes.shape[0]
    y = (jnp.asarray(rng.normal(size=3) * 0.3, jnp.float32), jnp.asarray(rng.normal(size=3), jnp.float32),
         jnp.asarray(rng.normal(size=19), jnp.float32), jnp.asarray(rng.normal(size=k), jnp.float32),
         jnp.asarray(rng.normal(size=(n_bones, 3)) * 0.4, jnp.float32))
    fast, plain = make_residuals(*args), _plain_residuals(*args)
    np.testing.assert_allclose(fast(y, None), plain(y), atol=1e-5)
    flat = lambda jac: np.concatenate([np.asarray(j).reshape(len(np.asarray(j)), -1) for j in jac], axis=1)  # noqa: E731
    got, want = flat(jax.jacfwd(lambda y: fast(y, None))(y)), flat(jax.jacfwd(plain)(y))
    np.testing.assert_allclose(got, want, atol=2e-5 * np.abs(want).max())


def test_distinct_keeps_quarter_turns_apart():
    from jaxbody.inverse.placement import distinct

    def yaw(a):
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])

    starts = [(c, None, None, np.eye(3), yaw(a)) for c, a in [(1.0, 0.0), (1.1, 0.3), (1.2, np.pi), (1.3, 4.6),
                                                                 (0.9, 3.0)]]
    chosen = distinct(starts, 3)
    # 1.1 is 17 degrees from 1.0, 1.2 is 8 from 0.9; 1.3 is 92 and 96 away from those two
    assert [s[0] for s in chosen] == [0.9, 1.0, 1.3]


def test_rigid_search_finds_a_known_turn(mini_model):
    from jaxbody.inverse.body import body
    from jaxbody.inverse.placement import rigid_starts

    mean_v = np.asarray(body(mini_model, "rfe", jnp.zeros(19)), np.float64)
    rng = np.random.default_rng(0)
    pts = surface_points(mean_v, np.asarray(mini_model.faces), 300, rng)
    a = 2.0  # the scan is the mean body turned by a about z and moved
    r = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])
    scan = pts @ r.T + [0.4, -0.2, 0.3]
    best = min(rigid_starts(mean_v, np.asarray(mini_model.faces), scan, [np.eye(3)], 12, 320), key=lambda s: s[0])
    np.testing.assert_allclose(best[4] @ r, np.eye(3), atol=0.05)  # the scan -> model rotation undoes r
    assert best[0] < 5e-5  # m^2, mean squared point distance: a coarse search (12 turns), about 5 mm RMS here


def test_limb_prior_stiffens_where_the_scan_has_no_limb(body):
    from jaxbody.inverse.icp import pair as _pair
    from jaxbody.inverse.residual import POSE_PRIOR, UNSEEN_POSE_PRIOR, limb_pose_priors, limb_visibility
    from jaxbody.inverse.skeleton import skeleton

    model, v = body
    sk = skeleton(model)
    assert sk.names == ("left shoulder", "right shoulder", "left elbow", "right elbow", "left hip", "right hip",
                        "left knee", "right knee")  # Anny's topology: Anny's skeleton
    params = (jnp.zeros(3), jnp.zeros(3), jnp.asarray((np.zeros(19)), jnp.float32),
              jnp.zeros(model.residual_modes.shape[0]), jnp.zeros((len(sk.names), 3)))
    arm, leg = np.asarray(model.arm_shares), np.asarray(model.leg_shares)
    whole = surface_points(v, np.asarray(model.faces), 3000, np.random.default_rng(0))

    def priors(points):
        idx, _, dist, _ = _pair(model, "rfe", sk, params, points)
        return dict(zip(sk.names, limb_pose_priors(limb_visibility(model, sk), idx, dist)))

    seen = dict.fromkeys(sk.names, POSE_PRIOR)
    assert priors(whole) == pytest.approx(seen)
    no_left = whole[cKDTree(v[arm[0] > 0.5]).query(whole)[0] > 0.03]  # the left arm cut away
    assert priors(no_left) == pytest.approx(seen | {"left shoulder": UNSEEN_POSE_PRIOR,
                                                    "left elbow": UNSEEN_POSE_PRIOR})
    no_right_leg = whole[cKDTree(v[leg[1] > 0.5]).query(whole)[0] > 0.03]
    assert priors(no_right_leg) == pytest.approx(seen | {"right hip": UNSEEN_POSE_PRIOR,
                                                         "right knee": UNSEEN_POSE_PRIOR})
    no_left_forearm = whole[cKDTree(v[np.asarray(sk.reach)[sk.row("left elbow")] > 0.5]).query(whole)[0] > 0.03]
    assert priors(no_left_forearm) == pytest.approx(seen | {"left elbow": UNSEEN_POSE_PRIOR})  # the upper arm shows


def test_measurement_std_is_the_gaussian_posterior():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(40, 6))
    data, prior, dm = a.T @ a, np.diag(rng.uniform(0.5, 2.0, 6)), rng.normal(size=(19, 6))
    floor, term, unseen = rng.uniform(0, 2, 19), rng.uniform(0, 20, 19), rng.uniform(0, 1, 19)
    zero = np.zeros(19)
    # Monte Carlo, independently of the closed form: draw the body's parameters from the Laplace posterior, push
    # them through the measurements' (linear) map, add the floor and unseen terms as independent noise.
    cov = np.linalg.inv(data + prior)
    draws = rng.multivariate_normal(np.zeros(6), cov, 200_000) @ dm.T
    draws += rng.normal(size=draws.shape) * np.sqrt(floor**2 + (term * unseen) ** 2)
    got = measurement_std((data, prior, dm, unseen, zero, 0.0), 1.0, floor, term)
    np.testing.assert_allclose(got, draws.std(0), rtol=0.01)
    for kappa in (1.0, 10.0):
        want = np.sqrt(np.diag(dm @ np.linalg.inv(data / kappa + prior) @ dm.T) + floor**2 + (term * unseen) ** 2)
        np.testing.assert_allclose(measurement_std((data, prior, dm, unseen, zero, 0.0), kappa, floor, term), want,
                                   rtol=1e-10)
    # No data: the prior's spread (a part the scan does not show); more data, less uncertainty.
    none = measurement_std((0 * data, prior, dm, unseen, zero, 0.0), 1.0, zero, zero)
    np.testing.assert_allclose(none, np.sqrt(np.diag(dm @ np.linalg.inv(prior) @ dm.T)))
    more = measurement_std((4 * data, prior, dm, unseen, zero, 0.0), 1.0, zero, zero)
    assert np.all(more < measurement_std((data, prior, dm, unseen, zero, 0.0), 1.0, zero, zero))
    # Measured on the scan: the body's posterior counts for the share of the path the scan does not show.
    half = measurement_std((data, prior, dm, unseen, np.full(19, 0.5), 0.0), 1.0, zero, zero)
    np.testing.assert_allclose(half, 0.5 * measurement_std((data, prior, dm, unseen, zero, 0.0), 1.0, zero, zero))
    np.testing.assert_allclose(measurement_std((data, prior, dm, unseen, np.ones(19), 0.0), 1.0, floor, term),
                               np.sqrt(floor**2 + (term * unseen) ** 2))
    # A body the model cannot take: the mismatch term times the excess residual adds in quadrature.
    base = measurement_std((data, prior, dm, unseen, zero, 3.0), 1.0, floor, term)
    far = measurement_std((data, prior, dm, unseen, zero, 3.0), 1.0, floor, term, np.full(19, 2.0))
    np.testing.assert_allclose(far**2 - base**2, 36.0)
    kappa, floor, term = calibration("no such sex")
    assert kappa == 1.0 and not floor.any() and not term.any()
    for sex in ("female", "male"):  # shipped, from benchmarks/inverse_fit.py --calibrate
        kappa, floor, term = calibration(sex)
        assert kappa > 0 and floor.shape == term.shape == (19,) and np.all(floor >= 0) and np.all(term >= 0)
        assert floor.any() and term.any()


def test_unseen_shares_of_a_path(mini_model):
    from jaxbody.inverse.uncertainty import unseen_shares

    v = np.asarray(mini_model.template, np.float64)
    d = mini_model.definition
    where = np.einsum("pk,pkj->pj", np.asarray(d.point_weights), v[np.asarray(d.point_vertices)])
    which = np.asarray(d.point_measurement)
    chest = list(MEASUREMENT_NAMES).index("chest")
    np.testing.assert_allclose(unseen_shares(d, v, where, 1.0)[1:], 0.0)  # every path point has a scan point
    front = where[(which != chest) | (where[:, 1] < np.median(where[which == chest, 1]))]  # half the chest loop
    shares = unseen_shares(d, v, front, 0.7)
    assert 0.4 < shares[chest] < 0.6 and shares[0] == pytest.approx(0.3)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["back half removed", "single view", "arms removed", "head and feet removed",
                                  "small share, mesh"])
def test_fit_each_scan_kind(body, kind):
    from jaxbody.inverse.fit import fit_scan
    from jaxbody.measurements.measure import measure

    model, v = body
    truth = np.asarray(measure(model.definition, jnp.asarray(v, jnp.float32)))
    scan = scan_body(v, np.asarray(model.faces), kind, np.random.default_rng(1),
                     arm_shares=np.asarray(model.arm_shares))
    if kind == "small share, mesh":
        # 12.5 % of one side does not pin the body down (docs/inverse.md): refused with the reason,
        # through the mesh path (its faces sampled), never answered with a wrong body.
        with pytest.raises(ScanError, match="does not tell where the body stands|not a body"):
            fit_scan(model, scan["points"], faces=scan["faces"])
        return
    fit = fit_scan(model, scan["points"])
    est = np.array([fit.measurements[k] for k in MEASUREMENT_NAMES])
    std = np.array([fit.uncertainty[k] for k in MEASUREMENT_NAMES])
    assert np.abs(est - truth)[1:].mean() < 10.0, kind
    moved = v @ scan["rotation"].T + scan["translation"]
    assert np.percentile(np.linalg.norm(fit.vertices - moved, axis=1), 95) < 0.03
    assert np.all(std > 0) and np.isfinite(std).all()


def test_read_scan_keeps_a_meshs_faces(tmp_path):
    import trimesh

    from jaxbody.data.mesh_io import read_scan

    v, f = icosphere(subdivisions=2, radius=0.5)
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "m.ply")
    trimesh.PointCloud(v).export(tmp_path / "c.ply")
    np.savetxt(tmp_path / "c.xyz", v)
    points, faces = read_scan(tmp_path / "m.ply")
    assert faces is not None and faces.shape == f.shape and faces.max() < len(points)
    np.testing.assert_allclose(np.sort(np.linalg.norm(points[faces].mean(1), axis=1)),
                               np.sort(np.linalg.norm(v[f].mean(1), axis=1)), atol=1e-6)
    for cloud in ("c.ply", "c.xyz"):
        points, faces = read_scan(tmp_path / cloud)
        assert faces is None and points.shape == v.shape
    with pytest.raises(ValueError, match="no points|could not be read"):
        (tmp_path / "bad.ply").write_bytes(b"ply\nformat garbage\n")
        read_scan(tmp_path / "bad.ply")


def test_seen_share_of_half_a_sphere():
    from jaxbody.inverse.is_body import seen_share

    v, f = icosphere(subdivisions=4, radius=0.5)
    pts = surface_points(v, f, 40000, np.random.default_rng(0))
    assert seen_share(v, f, pts) > 0.99
    assert abs(seen_share(v, f, pts[pts[:, 0] > 0]) - 0.5) < 0.03
    cap = pts[pts[:, 0] > 0.35]  # a cap above x holds (1 - x / r) / 2 of a sphere's area: 15 %
    assert abs(seen_share(v, f, cap) - 0.15) < 0.03  # within SEEN_DISTANCE of the cap's rim counts as seen too


def test_the_placement_rule_refuses_below_its_margin_naming_both():
    from jaxbody.inverse.is_body import MIN_PLACEMENT_MARGIN, check_placed

    assert check_placed(MIN_PLACEMENT_MARGIN) == MIN_PLACEMENT_MARGIN and check_placed(np.inf) == np.inf
    low = 1.0 + (MIN_PLACEMENT_MARGIN - 1.0) / 2
    with pytest.raises(ScanError, match=f"only {low:.3f} times the best's.*at least {MIN_PLACEMENT_MARGIN:.3f}"):
        check_placed(low)
    with pytest.raises(ScanError, match="no placement could be fitted"):
        check_placed(float("nan"))


def test_the_spread_rule_refuses_above_its_threshold_naming_both():
    from jaxbody.inverse.is_body import MAX_SPREAD_LEFT, check_spread

    assert check_spread(MAX_SPREAD_LEFT) == MAX_SPREAD_LEFT and check_spread(0.0) == 0.0
    high = (1.0 + MAX_SPREAD_LEFT) / 2
    with pytest.raises(ScanError, match=f"keep {100 * high:.1f} % of people's spread.*at most "
                                        f"{100 * MAX_SPREAD_LEFT:.1f} %.*scan more of the person") as e:
        check_spread(high)
    assert "residual" not in str(e.value)
    with pytest.raises(ScanError, match=r"fits the body poorly \(residual 9.5 mm\)"):
        check_spread(high, residual_mm=9.46)
    with pytest.raises(ScanError, match="posterior could not be formed"):
        check_spread(float("nan"))


def test_spread_left_is_the_posteriors_std_over_the_populations():
    """Known answers: no data leaves all of people's spread (1); data as strong as the prior on every direction
    leaves 1/sqrt(2); the weight (the first measurement) is not counted; agreement with the covariances formed
    directly."""
    from jaxbody.inverse.uncertainty import spread_left

    rng = np.random.default_rng(0)
    k = 6
    a = rng.normal(size=(k, k))
    prior = a @ a.T + k * np.eye(k)
    dm = rng.normal(size=(19, k))
    assert spread_left((np.zeros((k, k)), prior, dm)) == pytest.approx(1.0)
    assert spread_left((prior, prior, dm)) == pytest.approx(1 / np.sqrt(2))
    b = rng.normal(size=(40, k))
    data = b.T @ b
    people = np.diag(dm @ np.linalg.inv(prior) @ dm.T)
    body = np.diag(dm @ np.linalg.inv(data + prior) @ dm.T)
    assert spread_left((data, prior, dm)) == pytest.approx(np.median(np.sqrt(body / people)[1:]))
    heavy = dm.copy()
    heavy[0] *= 1e6  # the weight alone changed: the same
    assert spread_left((data, prior, heavy)) == pytest.approx(spread_left((data, prior, dm)))


def test_the_placement_margin_counts_only_placements_turned_from_the_best():
    """Starts that settle on the best's placement are the same answer: the margin is the best fit turned by over
    a quarter turn, over the best; inf with none such, NaN with no finite cost, 1 for a tie at zero."""
    from jaxbody.deformation.articulation import rotation_matrix
    from jaxbody.inverse.placement import placement_margin

    def turn(deg):
        return np.asarray(rotation_matrix(jnp.array([0.0, 0.0, np.radians(deg)])), np.float64)

    assert placement_margin([1.0, 1.1, 3.0], [turn(0), turn(10), turn(180)]) == pytest.approx(3.0)  # 10 deg: same
    assert placement_margin([2.0, 1.0, 3.0], [turn(180), turn(0), turn(95)]) == pytest.approx(2.0)
    assert placement_margin([1.0, 1.2], [turn(0), turn(60)]) == np.inf  # settled on one placement
    assert placement_margin([1.0], [turn(0)]) == np.inf  # only one tried
    assert placement_margin([np.nan, 1.0, 1.5], [turn(0), turn(180), turn(0)]) == pytest.approx(1.5)
    assert placement_margin([1.0, np.nan], [turn(0), turn(180)]) == np.inf  # a diverged fit is no alternative
    assert np.isnan(placement_margin([np.nan, np.inf], [turn(0), turn(180)]))
    assert placement_margin([0.0, 0.0], [turn(0), turn(180)]) == 1.0 and placement_margin(
        [0.0, 1.0], [turn(0), turn(180)]) == np.inf
