"""Inverse mode: measurements and a complete body from a scan or partial mesh.

The scan (points, any topology, holes, noise, arbitrary placement, metres) is
brought into the model's frame by a rigid motion (rotation vector w,
translation t), and the model body v(x, z, theta) = A(x @ linear + offset +
z @ modes; theta) (affine in the 19 standardized features x, plus the
population's residual shape modes of :mod:`jaxbody.training.residual`, z their
coefficients in population standard deviations, then posed by linear blend
skinning, A, turning bone l by rotation vector theta_l: on Anny's topology
Anny's skeleton with each shoulder, elbow, hip and knee free, else each arm
about its shoulder and each leg about its hip, :mod:`jaxbody.inverse.skeleton`:
scans do not hold their limbs at the training pose's angle) is fitted:

    min_{w, t, x, z, theta}  sum_i rho( n_i . (R(w) p_i + t - v_{j_i}(x, z, theta)) )
                             + lam^2 (x^T C^-1 x + ||z||^2) + tau^2 ||w_xy||^2 + kappa^2 ||theta||^2

C the training population's covariance of x (the measurements are strongly
correlated, so an isotropic prior would admit bodies nobody has) and w_xy the
tilt. Both shape terms are the population's own Gaussian, so what the scan
does not show (the back of a front-only scan, the arms of an armless one) is
completed the way the training bodies vary, not by a smooth continuation.

It is an ICP-style loop: each round re-pairs every scan point p_i with its
nearest body vertex j_i (normal n_i), sets robust (Huber) weights from the
current residuals, and solves the weighted least-squares problem with
Optimistix's Levenberg-Marquardt. The scan is first cleared of floors, walls and
detached things (:mod:`jaxbody.inverse.clutter`), thinned evenly over space,
so densely sampled regions do not outweigh the rest, and stood up both ways
(its longest axis turned onto z head up and head down, see
:func:`upright_rotations`); the fit starts from the mean body after a coarse
rigid search over the rotation about the vertical and a few horizontal offsets (the
best few distinct placements then get a short shape fit, and the best is
kept), with a wide robust kernel and a stiff prior that both narrow round by
round (far from the answer every pair is an outlier of a 1 cm
kernel, and one unconstrained step lands on extreme bodies).

Last, the fitted body is conformed to the scan surface along its normals
(:mod:`jaxbody.inverse.conform`): the model space cannot take every shape (a real
scan is not one of the training bodies), and a millimetre of offset on a
girth's loop is 6 mm of girth. With ``on_scan``, each measurement is then taken
on the scan itself where the scan shows its path (:mod:`jaxbody.inverse.on_scan`),
the conformed body bridging what it does not show.

The fit decides from the data what it saw: a limb with (almost) no scan
points near it keeps the population's pose under a stiff prior instead of
swinging free, and the uncertainty of what the scan does not show grows to
the population's spread (:mod:`jaxbody.inverse.uncertainty`).

Speed: each round (:mod:`jaxbody.inverse.icp`) takes a few Levenberg-Marquardt
steps on the normal equations, with the residual's Jacobian in closed form
(:mod:`jaxbody.inverse.residual`); the coarse rigid search is
:mod:`jaxbody.inverse.placement`. Point counts are padded to fixed sizes, so
one process compiles once.

Outputs: the 19 measurements (the conformed body's turned back to
the training pose, as a tape measures a person standing so; with ``on_scan``
changed by what the scan shows of each path, the body's own beside them), the
completed mesh
(in the scan's pose and frame), the fit residual and a per-measurement uncertainty (a Laplace
posterior over the body for the share of each path the scan does not show, a calibrated floor, and a
mismatch term where the scan lies outside what the model can take; :mod:`jaxbody.inverse.uncertainty`).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from jaxbody.data.topology import centred
from jaxbody.deformation.articulation import rotation_matrix as _rotation
from jaxbody.errors import ConvergenceError, ScanError
from jaxbody.inverse.body import body, joint_rows, population_whitening
from jaxbody.inverse.clutter import Clutter, remove_clutter
from jaxbody.inverse.conform import conform
from jaxbody.inverse.icp import COARSE_POINTS, HUBER_M, MAX_POINTS, PRIOR, RIGID_POINTS, SETTLED, bucket, icp, pair
from jaxbody.inverse.is_body import (
    SCAN_CONTENTS_HINT,
    body_distance,
    check_is_body,
    check_placed,
    check_spread,
    gap_share,
    seen_share,
)
from jaxbody.inverse.on_scan import scan_offsets
from jaxbody.inverse.placement import distinct, placement_margin, rigid_starts
from jaxbody.inverse.scan import check_scan, even_subsample, surface_points, upright_rotations
from jaxbody.inverse.skeleton import joints, posed, skeleton, unpose
from jaxbody.inverse.uncertainty import (
    calibration,
    measurement_std,
    mismatch,
    posterior_terms,
    spread_left,
    unseen_shares,
)
from jaxbody.measurements.measure import measure
from jaxbody.measurements.names import MEASUREMENT_NAMES
from jaxbody.model.body_model import BodyModel

__all__ = ["fit_scan", "ScanFit"]

SIDES = ("left", "right")
SHORTLIST = 3  # distinct coarse placements fitted with shape before one is chosen
SHORTLIST_ROUNDS = 6
SHORTLIST_STEPS = 12  # per round of the shortlist's fits (600 points: cheap, and far from the answer)
CONFORM_POINTS = 20000
SURFACE_SAMPLES = 30000  # of a mesh scan's surface
ON_SCAN_POINTS = 200000  # at most, of the scan, for measuring on it (a mesh's surface is sampled this densely)


@dataclasses.dataclass(frozen=True)
class ScanFit:
    measurements: dict  # name -> mm (kg for weight): measured on the scan where it shows the path, else the body's
    model_measurements: dict  # name -> mm (kg): the fitted body's own, the scan not consulted
    shown: dict  # name -> share (0 to 1) of the measurement's path taken on the scan (jaxbody.inverse.on_scan)
    uncertainty: dict  # name -> one std, same units
    vertices: np.ndarray  # (V, 3) completed body in the scan's frame, metres
    faces: np.ndarray
    residual_mm: float  # RMS point-to-surface distance of the inlier scan points
    inlier_fraction: float
    rotation: np.ndarray  # (3, 3) scan -> model frame
    translation: np.ndarray  # (3,)
    converged: bool
    arm_rotation: np.ndarray  # (2, 3) rotation vectors (radians, model frame) of the arms about their shoulders
    leg_rotation: np.ndarray  # (2, 3) rotation vectors (radians, model frame) of the legs about their hips
    joint_rotations: dict  # each bone the fit turns ("left elbow", ...; jaxbody.inverse.skeleton) -> (3,) as above
    posterior_terms: tuple  # what the uncertainty is made of (jaxbody.inverse.uncertainty.posterior_terms)
    clutter: Clutter  # what was removed from the scan before the fit: floors, walls, detached things
    gap_share: float  # share of scan points in the fitted body's gaps (jaxbody.inverse.is_body.gap_share)
    seen_share: float  # share of the fitted body's surface the scan shows (jaxbody.inverse.is_body.seen_share)
    placement_margin: float  # best fit turned over a quarter turn from the best, its cost over the best's (>= 1;
    # inf: every start settled on one placement; jaxbody.inverse.placement.placement_margin, is_body.check_placed)
    body_distance: float  # std from real people of the fitted body (jaxbody.inverse.is_body.body_distance)
    spread_left: float  # of people's spread in the body's lengths, left by the scan (0 to 1; median over the 18;
    # jaxbody.inverse.uncertainty.spread_left, is_body.check_spread)


def fit_scan(model: BodyModel, points: np.ndarray, *, method: str = "rfe", n_yaw: int = 12, rounds: int = 40,
             seed: int = 0, conform_surface: bool = True, on_scan: bool = False, clean: bool = True,
             faces: np.ndarray | None = None, throw: bool = True, judge: bool = True) -> ScanFit:
    """Fit the model to scan points; see the module docstring.

    Args:
        model: a trained model of the scan's sex.
        points: (N, 3) scan points in metres, in any placement (any rotation and
            translation); a mesh's vertices or points sampled on its surface.
        method: the model body fitted (one of jaxbody.online.maps.METHODS); the
            residual modes (the RFE body's) complete each of them.
        n_yaw: rotations about the vertical tried by the coarse search.
        rounds: most ICP rounds of the full fit.
        seed: of the scan's thinning.
        conform_surface: conform the fitted body to the scan before measuring.
        on_scan: take each measurement on the scan where it shows the path
            (:mod:`jaxbody.inverse.on_scan`) instead of on the conformed body
            (``model_measurements`` holds the body's either way). Off by
            default: on the scans of docs/inverse_spring.md (200 000 points,
            2 mm noise) it is no better than the conformed body, and sparser
            scans leave its medians noisy.
        clean: remove floors, walls and detached things first (:mod:`jaxbody.inverse.clutter`).
        judge: refuse a scan that does not determine the body's placement, one
            that does not measure it, then one that is no body
            (:mod:`jaxbody.inverse.is_body`). False returns the fit anyway, its
            ``placement_margin``, ``spread_left``, ``gap_share`` and
            ``body_distance`` saying what the checks would have judged (how
            ``tools/derive_scan_thresholds.py`` chooses their thresholds).
        faces: (F, 3) triangles into points when the scan is a mesh: its surface
            is then sampled evenly (SURFACE_SAMPLES points), not its vertices,
            which crowd where the mesh is fine and leave large triangles bare.

    Raises:
        ScanError: a bad scan (see :func:`check_scan`) or mesh faces, a fitted
            body that does not fit it, a scan that fits the body nearly as well
            placed two ways (:func:`jaxbody.inverse.is_body.check_placed`), one that
            leaves the body's lengths as uncertain as people vary
            (:func:`jaxbody.inverse.is_body.check_spread`), or one that is not a
            body (:func:`jaxbody.inverse.is_body.check_is_body`).
        ConvergenceError: (with throw=True) the ICP loop ran out of rounds before its
            robust cost settled (changed by at most SETTLED between rounds with the
            prior at its final weight); with throw=False the fit is returned with
            ``converged`` False instead.
    """
    check_scan(points)
    try:  # scanner coordinates (1e5 m out) lose millimetres in the float32 fit: moved to the origin in float64 first
        points, offset = centred(points, source="the scan")
    except ValueError as e:
        raise ScanError(str(e)) from None
    rng = np.random.default_rng(seed)
    if faces is not None:  # its surface, sampled evenly (its vertices crowd where the mesh is fine)
        points = surface_points(points, faces, ON_SCAN_POINTS if on_scan else SURFACE_SAMPLES, rng)
    clutter = Clutter(planes=(), on_planes=0, detached=0)
    if clean:
        points, clutter = remove_clutter(points, rng)
        if len(points) < 200:
            raise ScanError(f"the scan holds no body: {clutter.on_planes} of its points lie on floors or walls and "
                            f"{clutter.detached} on detached things, leaving {len(points)}")
    if faces is not None:
        many, points = points, points[:SURFACE_SAMPLES]  # uniform samples: any of them are uniform too
    else:
        many = points if len(points) <= ON_SCAN_POINTS else points[rng.choice(len(points), ON_SCAN_POINTS,
                                                                              replace=False)]
    faces = np.ascontiguousarray(np.asarray(model.faces, np.int32))
    z0 = jnp.zeros(model.residual_modes.shape[0], jnp.float32)
    sk = skeleton(model)
    heads = joint_rows(model, method, sk)  # the body's map at the joints: fixed through every solve of the fit
    theta0 = jnp.zeros((len(sk.names), 3), jnp.float32)
    sub = even_subsample(points, MAX_POINTS, rng)
    coarse = even_subsample(sub, COARSE_POINTS, rng)
    d = len(MEASUREMENT_NAMES)
    x0 = np.zeros(d, np.float32)
    whitening = jnp.asarray(population_whitening(model), jnp.float32)
    mean_v = np.asarray(body(model, method, jnp.asarray(x0)))

    # Coarse search: the mean body moved rigidly onto the scan from many starts.
    rigid = even_subsample(coarse, RIGID_POINTS, rng)
    starts = rigid_starts(mean_v, faces, rigid, upright_rotations(sub), n_yaw, bucket(len(rigid)))

    # A rigid mean body cannot always tell a body's front from its back; the best
    # few distinct placements are fitted with shape, on the coarse points, and the
    # one that fits best is kept.
    best, costs, turns = None, [], []
    for _, w, t, upright, _ in distinct(starts, SHORTLIST):
        params = (jnp.asarray(w), jnp.asarray(t), jnp.asarray(x0), z0, theta0)
        params, cost, _, _ = icp(model, method, sk, heads, params, coarse @ upright.T, whitening, SHORTLIST_ROUNDS,
                                  steps=SHORTLIST_STEPS)
        # Chosen by the fit's own objective, prior included: a wrong placement of a partial
        # scan can fit its points nearly as well, but only as a body nobody has.
        cost += PRIOR**2 * float(jnp.sum((whitening @ params[2]) ** 2) + jnp.sum(params[3] ** 2)) / len(coarse)
        costs.append(cost)
        turns.append(np.asarray(_rotation(params[0]), np.float64) @ upright)
        if best is None or cost < best[0] or not np.isfinite(best[0]):  # a diverged fit is never the best
            best = (cost, params, upright)
    _, params, upright = best
    # How clearly the scan places the body: a placement turned by over a quarter turn that fits nearly as well
    # means the scan could be either (a strip of one side, a featureless shape), whatever share it shows.
    margin = placement_margin(costs, turns)
    if judge:
        check_placed(margin)  # first, and before the full fit: the order the thresholds are chosen in
    sub = sub @ upright.T

    # Full fit: pose and shape, re-pairing each round.
    params, _, converged, change = icp(model, method, sk, heads, params, sub, whitening, rounds, start=SHORTLIST_ROUNDS)
    idx, n, dist, plane = pair(model, method, sk, params, sub)
    w, t, x, z, theta = (np.asarray(p) for p in params)
    inliers = plane < 3 * HUBER_M
    residual_mm = float(np.sqrt(np.mean(plane[inliers] ** 2)) * 1000) if inliers.any() else float("inf")

    if throw and not converged:
        raise ConvergenceError("fit_scan", change, SETTLED,
                               f"{rounds} ICP rounds without the robust cost settling: the residual is its last "
                               f"relative change between rounds; the fit is {residual_mm:.1f} mm from the "
                               f"{100 * inliers.mean():.0f} % of points within 3 cm. The scan may not be a body in "
                               "the model's pose (standing, arms lowered), or it is of another sex; or "
                               + SCAN_CONTENTS_HINT)
    if inliers.mean() < 0.5 or residual_mm > 15.0:
        raise ScanError(
            f"the fitted body does not fit the scan ({100 * inliers.mean():.0f} % of points within 3 cm, residual "
            f"{residual_mm:.1f} mm): the scan may not be a body in the model's pose (standing, arms lowered), or "
            "it is of another sex; or " + SCAN_CONTENTS_HINT
        )
    shape = body(model, method, jnp.asarray(x), jnp.asarray(z))  # in the training pose
    fitted = posed(sk, shape, jnp.asarray(theta))
    rot = np.asarray(_rotation(jnp.asarray(w)), np.float64) @ upright  # scan -> model frame, all of it
    dense = even_subsample(points, CONFORM_POINTS, rng) @ rot.T + np.asarray(t, np.float64)
    if conform_surface:
        fitted, _ = conform(np.asarray(fitted, np.float64), faces, dense, pad_to=int(1.05 * CONFORM_POINTS))
        fitted = jnp.asarray(fitted, jnp.float32)
    # Measured in the training pose, as a tape measures a person standing so: turned back.
    standing = unpose(sk, fitted, joints(sk, shape), jnp.asarray(theta))
    own = np.asarray(measure(model.definition, standing))
    placed, surface = sub @ np.asarray(_rotation(jnp.asarray(w)), np.float64).T + t, np.asarray(fitted, np.float64)
    seen = seen_share(surface, faces, dense)
    terms = posterior_terms(model, method, x, z, sk, theta, np.asarray(whitening, np.float64),
                            sub[inliers] @ np.asarray(_rotation(jnp.asarray(w))).T + t, idx[inliers],
                            n[inliers], plane[inliers],
                            unseen_shares(model.definition, np.asarray(fitted), dense, seen), np.zeros(len(own)),
                            pad_to=bucket(len(sub)))
    # A scan sparser than the point budget (not thinned: sub is all of it) counts as if sampled to it: the rule
    # judges coverage and fit, not density.
    spread = spread_left(terms, density=max(1.0, MAX_POINTS / len(points)))
    if judge:  # the order the thresholds are chosen in: placement (above), spread, then gaps
        check_spread(spread, residual_mm)
    gaps = check_is_body(model, x, own, surface, placed) if judge else gap_share(placed, surface)
    change, shown = np.zeros(len(own)), np.zeros(len(own))
    if on_scan:  # after the checks: the scan's paths cost seconds on a dense scan
        change, shown = scan_offsets(model.definition, np.asarray(fitted, np.float64), faces,
                                     many @ rot.T + np.asarray(t, np.float64))
        terms = (*terms[:4], np.asarray(shown, np.float64), terms[5])
    values = own + change
    unc = measurement_std(terms, *calibration(model.sex), mismatch(model.sex))
    scan_frame = (np.asarray(fitted, np.float64) - t) @ rot + offset  # inverse rigid motion, back to the scan
    fit = ScanFit(
        measurements={k: float(v) for k, v in zip(MEASUREMENT_NAMES, values)},
        model_measurements={k: float(v) for k, v in zip(MEASUREMENT_NAMES, own)},
        shown={k: float(v) for k, v in zip(MEASUREMENT_NAMES, shown)},
        uncertainty={k: float(v) for k, v in zip(MEASUREMENT_NAMES, unc)},
        vertices=scan_frame, faces=np.asarray(model.faces), residual_mm=residual_mm,
        inlier_fraction=float(inliers.mean()), rotation=rot, translation=np.asarray(t, np.float64) - rot @ offset,
        converged=bool(converged), arm_rotation=theta[[sk.row(f"{s} shoulder") for s in SIDES]].astype(np.float64),
        leg_rotation=theta[[sk.row(f"{s} hip") for s in SIDES]].astype(np.float64),
        joint_rotations={k: np.asarray(r, np.float64) for k, r in zip(sk.names, theta)}, posterior_terms=terms,
        clutter=clutter, gap_share=gaps,
        seen_share=seen, placement_margin=margin, body_distance=body_distance(model, x, own), spread_left=spread,
    )
    return fit
