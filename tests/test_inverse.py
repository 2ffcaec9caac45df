import json

import numpy as np
import pytest

from jaxbody.errors import ConvergenceError, ScanError
from jaxbody.inverse.fit import fit_scan
from jaxbody.inverse.scan import check_scan, upright_rotations
from jaxbody.measurements import MEASUREMENT_NAMES


def body_like_points(n=3000, seed=0):
    """A rough standing-body-sized point cloud (an ellipsoid 1.7 m tall)."""
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    return p * [0.2, 0.12, 0.85] + [0, 0, 0.85]


def test_bad_scans():
    with pytest.raises(ScanError, match="at least 200"):
        check_scan(np.zeros((0, 3)))
    with pytest.raises(ScanError, match="shape"):
        check_scan(np.zeros((500, 2)))
    with pytest.raises(ScanError, match="NaN"):
        check_scan(np.full((500, 3), np.nan))
    flat = body_like_points()
    flat[:, 1] = 0.0
    with pytest.raises(ScanError, match="degenerate"):
        check_scan(flat)
    with pytest.raises(ScanError, match="millimetres.*--scan-units mm"):
        check_scan(body_like_points() * 1000)
    with pytest.raises(ScanError, match="centimetres"):
        check_scan(body_like_points() * 100)
    with pytest.raises(ScanError, match="too small"):
        check_scan(body_like_points() * 0.1)
    check_scan(body_like_points())


def rotation_about(axis, angle):
    k = np.cross(np.eye(3), np.asarray(axis, float) / np.linalg.norm(axis))
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def test_upright_rotations():
    body = body_like_points()
    ident, over = upright_rotations(body)
    assert np.allclose(ident, np.eye(3)) and np.allclose(over @ [0, 0, 1.0], [0, 0, -1.0])
    tilted = body @ rotation_about([1, 0, 0], np.radians(20)).T  # within 30 degrees: keeps its vertical
    assert np.allclose(upright_rotations(tilted)[0], np.eye(3))
    r = rotation_about([1, 2, 0.5], 1.3)
    lying = body @ r.T
    candidates = upright_rotations(lying)
    assert len(candidates) == 2
    for c in candidates:
        assert np.allclose(c @ c.T, np.eye(3), atol=1e-9) and np.isclose(np.linalg.det(c), 1.0)
        # Each stands the body's long axis on z, one of them head up.
        stood = (lying - lying.mean(0)) @ c.T
        assert np.ptp(stood[:, 2]) > 1.6
    heads = [np.sign(((r @ [0, 0, 1.0]) @ c.T)[2]) for c in candidates]
    assert sorted(heads) == [-1.0, 1.0]


SCAN_TURN = np.array([[np.cos(1.1), -np.sin(1.1), 0], [np.sin(1.1), np.cos(1.1), 0], [0, 0, 1]])
SCAN_SHIFT = np.array([0.3, -1.2, 0.05])


@pytest.fixture(scope="module")
def scanned(mini_model_path):
    from jaxbody.evaluation.experiments import test_split
    from jaxbody.measurements.measure import measure_batch
    from jaxbody.model.file import load_model
    from tests.conftest import quick_dataset

    model = load_model(mini_model_path)
    test = test_split(model, quick_dataset("female"))
    v = test.vertices[0].astype(np.float64)
    r, t = SCAN_TURN, SCAN_SHIFT
    scan = v @ r.T + t + np.random.default_rng(0).normal(size=v.shape) * 0.002
    return model, scan, v @ r.T + t, measure_batch(model.definition, test.vertices[:1])[0]


@pytest.mark.slow
def test_fit_scan_end_to_end(scanned):
    model, scan, placed, truth = scanned
    fit = fit_scan(model, scan)
    est = np.array([fit.measurements[k] for k in MEASUREMENT_NAMES])
    # Tolerances about 1.5-2x what the fit reaches here (length MAE 3.6 mm, height 0.3 mm, weight 0.3 kg, the
    # completed body 1.1 mm from the truth on average, 2.1 mm residual: 2 mm of scanner noise).
    assert fit.converged and fit.residual_mm < 3.0
    assert np.abs(est - truth)[1:].mean() < 6.0 and abs(est[0] - truth[0]) < 1.0
    assert np.abs(est[1] - truth[1]) < 2.0  # height
    d = np.linalg.norm(fit.vertices - placed, axis=1) * 1000  # completion, in the scan's frame
    assert d.mean() < 2.5
    assert all(np.isfinite(v) and v >= 0 for v in fit.uncertainty.values())
    # The verdicts' figures, as the checks computed them: (almost) none of a body's scan in its gaps, all seen.
    from jaxbody.inverse.is_body import MAX_GAP_SHARE, seen_share
    assert fit.gap_share < min(1e-3, MAX_GAP_SHARE)  # every point of a body's own scan lies on its surface
    assert fit.seen_share > 0.95
    assert fit.seen_share == pytest.approx(seen_share(fit.vertices, fit.faces, scan), abs=0.02)
    # The placement found undoes the scan's: its rotation is r's inverse, its horizontal shift -r^T t (the height
    # differs by where the model puts the floor).
    r, t = SCAN_TURN, SCAN_SHIFT
    np.testing.assert_allclose(fit.rotation @ r, np.eye(3), atol=0.01)
    np.testing.assert_allclose(fit.translation[:2], (-r.T @ t)[:2], atol=0.01)
    # Conforming to the (2 mm noisy) scan surface does not take the completed body
    # away from the truth: where the model body already lies within about a
    # millimetre of it (as on this population) it stays there, within 0.25 mm.
    bare = fit_scan(model, scan, conform_surface=False)
    np.testing.assert_allclose(bare.rotation, fit.rotation, atol=1e-6)
    assert d.mean() < np.linalg.norm(bare.vertices - placed, axis=1).mean() * 1000 + 0.25


@pytest.mark.slow
def test_fit_scan_reports_non_convergence(mini_model_path):
    from jaxbody.model.file import load_model

    # Unjudged: the crude body-like cloud does not place the mini model's body clearly (a placement refusal would
    # come first); the convergence report is the same either way.
    with pytest.raises(ConvergenceError, match="fit_scan did not converge") as info:
        fit_scan(load_model(mini_model_path), body_like_points(), rounds=1, judge=False)
    assert info.value.solve == "fit_scan" and info.value.residual > 0


@pytest.mark.slow
def test_fit_scan_cli(scanned, mini_model_path, tmp_path, capsys):
    import trimesh

    from jaxbody.cli import main

    _, scan, _, truth = scanned
    mm_scan = tmp_path / "scan_mm.ply"
    trimesh.PointCloud(scan * 1000).export(mm_scan)
    assert main(["fit-scan", str(mm_scan), "--model", str(mini_model_path), "--json"]) == 3
    assert "millimetres" in capsys.readouterr().err
    out = tmp_path / "done.obj"
    assert main(["fit-scan", str(mm_scan), "--model", str(mini_model_path), "--scan-units", "mm", "--json",
                 "-o", str(out)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res["measurements"]) == set(res["model_measurements"]) == set(res["shown"]) == set(MEASUREMENT_NAMES)
    assert out.exists() and res["clutter_points_removed"] == 0
    from jaxbody.data.mesh_io import read_scan
    from jaxbody.inverse import is_body
    from jaxbody.model.file import load_model

    points, faces = read_scan(mm_scan)  # the points the command read, as it scales them
    fit = fit_scan(load_model(mini_model_path), points * 0.001, faces=faces)
    assert res["seen_share"] == pytest.approx(fit.seen_share, abs=1e-6)
    for key in ("placement_margin", "spread_left", "gap_share", "body_distance"):
        value = getattr(fit, key)
        assert res["checks"][key] == (pytest.approx(value, rel=1e-6, abs=1e-9) if np.isfinite(value) else None)
    assert 0.0 <= res["checks"]["spread_left"] <= is_body.MAX_SPREAD_LEFT
    assert np.asarray(res["arm_rotation_rad"]).shape == np.asarray(res["leg_rotation_rad"]).shape == (2, 3)
    assert set(res["joint_rotations_rad"]) == set(fit.joint_rotations)  # each shoulder, elbow, hip and knee
    np.testing.assert_allclose(res["joint_rotations_rad"]["left elbow"], fit.joint_rotations["left elbow"], atol=1e-4)
    np.testing.assert_allclose(res["arm_rotation_rad"][0], fit.joint_rotations["left shoulder"], atol=1e-4)
    assert abs(res["measurements"]["height"] - truth[1]) < 15.0
    assert main(["fit-scan", str(tmp_path / "missing.ply"), "--model", str(mini_model_path)]) == 2


@pytest.mark.slow
def test_fit_scan_any_up_axis(scanned):
    """A y-up file (the common OBJ convention), turned about y too: found, measured and placed back."""
    model, scan, placed, truth = scanned
    r = rotation_about([0, 1, 0], 0.7) @ rotation_about([1, 0, 0], -np.pi / 2)
    fit = fit_scan(model, scan @ r.T)
    est = np.array([fit.measurements[k] for k in MEASUREMENT_NAMES])
    assert abs(est[1] - truth[1]) < 15.0 and np.abs(est - truth)[1:].mean() < 25.0
    # The found rotation takes the scan's up axis (r's image of z) back to z.
    np.testing.assert_allclose(fit.rotation @ (r @ [0, 0, 1.0]), [0, 0, 1.0], atol=0.05)
    d = np.linalg.norm(fit.vertices - placed @ r.T, axis=1) * 1000
    assert d.mean() < 25.0


def _rig_posed(v, turns):
    """The body v posed by Anny's skeleton through the export's skinning (not the fit's code): ``turns`` maps a
    bone of the rig to a rotation vector (radians)."""
    import jax.numpy as jnp

    from jaxbody.data.rig import load_rig, regress_joints
    from jaxbody.deformation.articulation import rotation_matrix
    from jaxbody.deformation.skinning import identity_pose, skin

    rig = load_rig()
    local = identity_pose(rig)
    for bone, w in turns.items():
        local = local.at[rig.index(bone)].set(rotation_matrix(jnp.asarray(w, jnp.float32)))
    u = jnp.asarray(v, jnp.float32)
    return np.asarray(skin(rig, u, regress_joints(rig, u), local), np.float64)


@pytest.mark.slow
def test_fit_scan_follows_turned_arms(scanned):
    """A scan whose arms are held at another angle: the fit turns the model's arms to match."""
    from jaxbody.evaluation.experiments import test_split
    from tests.conftest import quick_dataset

    model, _, _, truth = scanned

    v = test_split(model, quick_dataset("female")).vertices[0]
    theta = np.array([[0.0, -0.3, 0.0], [0.0, 0.3, 0.0]])  # both arms turned 17 degrees, mirror-symmetrically
    posed = _rig_posed(v, {"upperarm01.L": theta[0], "upperarm01.R": theta[1]})
    scan = posed + np.random.default_rng(1).normal(size=posed.shape) * 0.002
    fit = fit_scan(model, scan)
    np.testing.assert_allclose(fit.rotation @ fit.rotation.T, np.eye(3), atol=1e-5)
    turned = np.einsum("ij,sj->si", fit.rotation.T, fit.arm_rotation)  # rotation vectors in the scan's frame
    np.testing.assert_allclose(turned, theta, atol=0.05)
    d = np.linalg.norm(fit.vertices - posed, axis=1) * 1000
    assert d.mean() < 3.0
    est = np.array([fit.measurements[k] for k in MEASUREMENT_NAMES])
    assert abs(est[1] - truth[1]) < 3.0 and np.abs(est - truth)[1:].mean() < 6.0  # as the standing scan


@pytest.mark.slow
def test_fit_scan_follows_spread_legs(scanned):
    """A scan standing with the legs 8 degrees apart: the fit turns the model's legs about the hips to match,
    and measures the body back in the training pose."""
    from jaxbody.evaluation.experiments import test_split
    from tests.conftest import quick_dataset

    model, _, _, truth = scanned
    v = test_split(model, quick_dataset("female")).vertices[0]
    spread = np.array([[0.0, -0.14, 0.0], [0.0, 0.14, 0.0]])  # the left leg at +x
    posed = _rig_posed(v, {"upperleg01.L": spread[0], "upperleg01.R": spread[1]})
    feet = np.asarray(v)[:, 2] < np.asarray(v)[:, 2].min() + 0.05
    apart = lambda u: np.ptp(u[feet, 0])  # noqa: E731 (the feet's spread across)
    assert apart(posed) > apart(np.asarray(v)) + 0.05  # spread, not crossed
    scan = posed + np.random.default_rng(1).normal(size=posed.shape) * 0.002
    fit = fit_scan(model, scan)
    turned = np.einsum("ij,sj->si", fit.rotation.T, fit.leg_rotation)  # rotation vectors in the scan's frame
    np.testing.assert_allclose(turned[:, 1], spread[:, 1], atol=0.03)  # the spread, within 1.7 degrees
    assert np.linalg.norm(fit.vertices - posed, axis=1).mean() * 1000 < 3.0
    est = np.array([fit.measurements[k] for k in MEASUREMENT_NAMES])
    assert np.abs(est - truth)[1:].mean() < 6.0  # as the standing scan (test_fit_scan_end_to_end)


@pytest.mark.slow
def test_fit_scan_bends_elbows_and_knees(scanned):
    """Elbows bent 30 degrees and knees 10: the fit bends the model's elbows and knees to match (Anny's
    skeleton), and measures the arms and legs straight again, in the training pose."""
    from jaxbody.evaluation.experiments import test_split
    from tests.conftest import quick_dataset

    model, _, _, truth = scanned
    v = test_split(model, quick_dataset("female")).vertices[0]
    elbow, knee = np.radians([-30.0, 0.0, 0.0]), np.radians([10.0, 0.0, 0.0])
    posed = _rig_posed(v, {"lowerarm01.L": elbow, "lowerarm01.R": elbow, "lowerleg01.L": knee,
                           "lowerleg01.R": knee})
    scan = posed + np.random.default_rng(1).normal(size=posed.shape) * 0.002
    fit = fit_scan(model, scan)
    got = {k: fit.rotation.T @ r for k, r in fit.joint_rotations.items()}  # in the scan's frame
    for side in ("left", "right"):
        np.testing.assert_allclose(got[f"{side} elbow"], elbow, atol=0.05)
        np.testing.assert_allclose(got[f"{side} knee"], knee, atol=0.05)
    assert np.linalg.norm(fit.vertices - posed, axis=1).mean() * 1000 < 3.0
    est = np.array([fit.measurements[k] for k in MEASUREMENT_NAMES])
    # Measured as the same body standing in the training pose is (the small test model's own limit: its arm
    # lengths read about 10 mm off there), not worse.
    standing = _rig_posed(v, {}) + np.random.default_rng(1).normal(size=posed.shape) * 0.002
    rest = np.array([fit_scan(model, standing).measurements[k] for k in MEASUREMENT_NAMES])
    assert np.abs(est - truth)[1:].max() < np.abs(rest - truth)[1:].max() + 2.0
    assert np.abs(est - truth)[1:].mean() < np.abs(rest - truth)[1:].mean() + 1.0
    arms = [MEASUREMENT_NAMES.index(k) for k in ("neck_shoulder_elbow_wrist", "shoulder_to_midhand")]
    assert (np.abs(est - truth)[arms] < np.abs(rest - truth)[arms] + 2.0).all()  # measured on the straight arm



def test_posed_bodies_rest_and_spread_legs():
    """Anny's own bodies of a dataset's people, in the rest pose and with the legs apart: the same body (the
    chest and head only lowered, as the spread feet bring the body down to the floor), the feet farther apart, and
    an unknown pose refused."""
    from jaxbody.evaluation.poses import posed_bodies
    from tests.conftest import quick_dataset

    people = quick_dataset("female").parameters[:2]
    rest, apart = posed_bodies(people, None), posed_bodies(people, "legs apart 8 deg")
    assert rest.shape == apart.shape == (2, 13718, 3)
    high = rest[0, :, 2] > 1.2  # the chest and head: above the legs' reach, moved only as the body sinks to the floor
    shift = apart[0, high] - rest[0, high]
    assert np.abs(shift - shift.mean(0)).max() < 1e-4 and np.abs(shift.mean(0)[:2]).max() < 1e-4
    feet = rest[0, :, 2] < 0.05
    assert np.ptp(apart[0, feet, 0]) > np.ptp(rest[0, feet, 0]) + 0.05
    with pytest.raises(ValueError, match="unknown pose"):
        posed_bodies(people, "cartwheel")


@pytest.mark.parametrize("pose", ["arms raised 20 deg", "arms lowered 15 deg", "elbows bent 30 deg",
                                  "legs apart 8 deg", "knees bent 15 deg"])
def test_the_rig_poses_as_anny_does(pose):
    """The fit's posing (the shipped rig: regressed joints, 4 weights a vertex) against Anny's own code on the same
    bodies, every evaluation pose: within about a millimetre (docs/rig.md's figure for the named poses)."""
    from jaxbody.evaluation.poses import POSES, posed_bodies, rig_posed
    from tests.conftest import quick_dataset

    assert pose in POSES
    people = quick_dataset("male").parameters[:2]
    rest, anny = posed_bodies(people, None), posed_bodies(people, pose)
    ours = rig_posed(rest, pose)
    shift = (ours - anny).mean(1, keepdims=True)  # where each sets the body on the floor (bent knees: the lowest
    assert np.abs(shift).max() < 0.004  # point differs by 2 mm): a translation, which no fit or measurement sees
    d = np.linalg.norm(ours - anny - shift, axis=2) * 1000
    assert np.linalg.norm(anny - rest, axis=2).max() > 0.1  # posed: a limb moved over 10 cm
    assert np.percentile(d, 99) < 2.5 and np.median(d) < 1.5 and d.max() < 10.0
    with pytest.raises(ValueError, match="unknown pose"):
        rig_posed(rest, "cartwheel")


@pytest.mark.slow
def test_the_spread_rule_is_judged_after_the_placement_and_before_the_gaps(scanned, monkeypatch):
    """With thresholds every scan crosses (a tiny spread and a tiny gap share), a placed body's scan is refused for
    its spread, not its gaps: the order the tool chooses them in."""
    from jaxbody.inverse import is_body

    model, scan, _, _ = scanned
    monkeypatch.setattr(is_body, "_shipped", lambda: (1e-9, 1.0, 1e-6))
    with pytest.raises(ScanError, match="does not measure the body.*residual"):
        fit_scan(model, scan)


@pytest.mark.slow
def test_a_sparse_scan_leaves_the_spread_a_dense_one_does(scanned):
    """The spread judges what a scan covers and how it fits, not how densely it was sampled: the same body's scan
    with a sixth of the fit's point budget reads about the same (counted at the budget), where its posterior alone
    leaves more."""
    from jaxbody.inverse.icp import MAX_POINTS
    from jaxbody.inverse.scan import even_subsample
    from jaxbody.inverse.uncertainty import spread_left

    model, scan, _, _ = scanned
    dense = fit_scan(model, scan, judge=False)
    few = even_subsample(scan, MAX_POINTS // 6, np.random.default_rng(1))  # as a coarse scanner spreads them
    sparse = fit_scan(model, few, judge=False)
    assert len(few) < MAX_POINTS / 5 and 0.75 < sparse.spread_left / dense.spread_left < 1.33
    assert spread_left(sparse.posterior_terms) > 1.5 * dense.spread_left  # unweighted: the point count shows
