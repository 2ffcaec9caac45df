"""Inverse mode: measurements and a complete body from a scan or partial mesh.

The scan (points, any topology, holes, noise, arbitrary placement, metres) is
brought into the model's frame by a rigid motion (rotation vector w,
translation t), and the model body v(x, z, theta) = A(x @ linear + offset +
z @ modes; theta) (affine in the 19 standardized features x, plus the
population's residual shape modes of :mod:`jaxbody.training.residual`, z their
coefficients in population standard deviations, with each arm then turned
about its shoulder by rotation vector theta_s, :mod:`jaxbody.deformation.articulation`:
scans do not hold their arms at the training pose's angle) is fitted:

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
Optimistix's Levenberg-Marquardt. The scan is first thinned evenly over space,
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
girth's loop is 6 mm of girth.

The fit decides from the data what it saw: an arm with (almost) no scan
points near it keeps the population's pose under a stiff prior instead of
swinging free, and the uncertainty of what the scan does not show grows to
the population's spread (:mod:`jaxbody.inverse.uncertainty`).

Speed: each round takes a few Levenberg-Marquardt steps on the normal
equations, with the residual's Jacobian in closed form
(:mod:`jaxbody.inverse.residual`); the coarse rigid search is
:mod:`jaxbody.inverse.placement`. Point counts are padded to fixed sizes, so
one process compiles once.

Outputs: the 19 measurements of the conformed body with its arms turned back to
the training pose (a tape measures a person standing so), the completed mesh
(in the scan's pose and frame), the fit residual and a per-measurement uncertainty (a Laplace
posterior over the body plus a calibrated floor, propagated through the
measurements' Jacobian).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx
from scipy.spatial import cKDTree

from jaxbody.data.mesh_graph import vertex_normals
from jaxbody.data.topology import centred
from jaxbody.deformation.articulation import rotation_matrix as _rotation
from jaxbody.deformation.articulation import unarticulate
from jaxbody.errors import ConvergenceError, ScanError
from jaxbody.inverse.body import body, paired, population_whitening, shoulder_rows
from jaxbody.inverse.conform import conform
from jaxbody.inverse.is_body import SCAN_CONTENTS_HINT, check_is_body, check_seen
from jaxbody.inverse.placement import distinct, rigid_starts
from jaxbody.inverse.residual import arm_pose_priors, arm_visibility, make_residuals
from jaxbody.inverse.scan import check_scan, even_subsample, surface_points, upright_rotations
from jaxbody.inverse.uncertainty import calibration, measurement_std, posterior_terms, unseen_shares
from jaxbody.measurements.measure import measure
from jaxbody.measurements.names import MEASUREMENT_NAMES
from jaxbody.model.body_model import BodyModel

__all__ = ["fit_scan", "ScanFit"]

HUBER_M = 0.01  # residuals beyond 1 cm count linearly
# Graduated robustness: far from the answer nearly every pair is beyond 1 cm, and a
# 1 cm kernel would flatten them all; the kernel starts wide and narrows.
HUBER_START = 0.04
PRIOR = 0.005  # weight of the population prior x^T C^-1 x + ||z||^2, in metres-equivalent residual units
PRIOR_START = 0.2  # the first rounds start stiff and halve the prior weight each round down to PRIOR
SHORTLIST = 3  # distinct coarse placements fitted with shape before one is chosen
SHORTLIST_ROUNDS = 6
MAX_POINTS = 2500
PAD = 64  # scan point counts are padded to a multiple of this with zero-weight points
STEPS_PER_ROUND = 8
SHORTLIST_STEPS = 12  # per round of the shortlist's fits (600 points: cheap, and far from the answer)
FINAL_STEPS = 30
COARSE_POINTS = 600
RIGID_POINTS = 300  # of the rigid search's many starts
CONFORM_POINTS = 20000
SURFACE_SAMPLES = 30000  # of a mesh scan's surface
SETTLED = 1e-2  # the ICP loop has converged when its robust cost changes by at most this share between rounds


@dataclasses.dataclass(frozen=True)
class ScanFit:
    measurements: dict  # name -> mm (kg for weight)
    uncertainty: dict  # name -> one std, same units
    vertices: np.ndarray  # (V, 3) completed body in the scan's frame, metres
    faces: np.ndarray
    residual_mm: float  # RMS point-to-surface distance of the inlier scan points
    inlier_fraction: float
    rotation: np.ndarray  # (3, 3) scan -> model frame
    translation: np.ndarray  # (3,)
    converged: bool
    arm_rotation: np.ndarray  # (2, 3) rotation vectors (radians, model frame) of the arms about their shoulders
    posterior_terms: tuple  # what the uncertainty is made of (jaxbody.inverse.uncertainty.posterior_terms)


@eqx.filter_jit
def _solve(paired, params, points, normals, weights, whitening, prior, pose_prior, max_steps):
    # Normal equations by Cholesky: the residual has ~4 P rows and ~95 columns, and XLA's QR of
    # that is ten times the cost of forming and factoring the 95 x 95 Gram matrix.
    residuals = make_residuals(paired, points, normals, weights, whitening, prior, pose_prior)
    solver = optx.LevenbergMarquardt(rtol=1e-5, atol=1e-7, linear_solver=lx.Normal(lx.Cholesky()))
    return optx.least_squares(residuals, solver, params, max_steps=max_steps, throw=False)


@eqx.filter_jit
def _posed_body(model, method, params):
    w, t, x, z, theta = params
    v = body(model, method, x, z, theta)
    return v, _rotation(w), t


def _pair(model, method, params, points):
    v, rot, t = (np.asarray(a) for a in _posed_body(model, method, params))
    n = vertex_normals(v, np.asarray(model.faces)).astype(np.float32)
    q = points @ rot.T + t
    dist, idx = cKDTree(v).query(q)
    plane = np.abs(np.sum((q - v[idx]) * n[idx], axis=1))
    return idx, n[idx], dist, plane


def _bucket(n: int) -> int:
    """The padded size of n thinned points: the jitted solves see one shape for almost every scan.

    Thinning keeps within 5 % of its target, so a count up to 5 % over RIGID_POINTS,
    COARSE_POINTS or MAX_POINTS is padded to that bound (rounded up to a multiple of PAD).
    """
    bound = next((int(1.05 * m) for m in (RIGID_POINTS, COARSE_POINTS, MAX_POINTS) if n <= 1.05 * m), n)
    return -(-bound // PAD) * PAD


def _pad(a, size):
    return np.concatenate([a, np.zeros((size - len(a), *a.shape[1:]), a.dtype)])


def _huber_weights(r, delta):
    return np.sqrt(np.minimum(1.0, delta / np.maximum(r, 1e-12)))


def fit_scan(model: BodyModel, points: np.ndarray, *, method: str = "rfe", n_yaw: int = 12, rounds: int = 40,
             seed: int = 0, conform_surface: bool = True, faces: np.ndarray | None = None,
             throw: bool = True) -> ScanFit:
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
        faces: (F, 3) triangles into points when the scan is a mesh: its surface
            is then sampled evenly (SURFACE_SAMPLES points), not its vertices,
            which crowd where the mesh is fine and leave large triangles bare.

    Raises:
        ScanError: a bad scan (see :func:`check_scan`) or mesh faces, a fitted
            body that does not fit it, a scan that shows too little of the body
            to place it (:func:`jaxbody.inverse.is_body.check_seen`), or one that
            is not a body (:func:`jaxbody.inverse.is_body.check_is_body`).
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
    if faces is not None:
        points = surface_points(points, faces, SURFACE_SAMPLES, rng)
    faces = np.ascontiguousarray(np.asarray(model.faces, np.int32))
    z0 = jnp.zeros(model.residual_modes.shape[0], jnp.float32)
    theta0 = jnp.zeros((2, 3), jnp.float32)
    sub = even_subsample(points, MAX_POINTS, rng)
    coarse = even_subsample(sub, COARSE_POINTS, rng)
    d = len(MEASUREMENT_NAMES)
    x0 = np.zeros(d, np.float32)
    whitening = jnp.asarray(population_whitening(model), jnp.float32)
    mean_v = np.asarray(body(model, method, jnp.asarray(x0)))

    # Coarse search: the mean body moved rigidly onto the scan from many starts.
    rigid = even_subsample(coarse, RIGID_POINTS, rng)
    starts = rigid_starts(mean_v, faces, rigid, upright_rotations(sub), n_yaw, _bucket(len(rigid)))

    # A rigid mean body cannot always tell a body's front from its back; the best
    # few distinct placements are fitted with shape, on the coarse points, and the
    # one that fits best is kept.
    best = None
    for _, w, t, upright, _ in distinct(starts, SHORTLIST):
        params = (jnp.asarray(w), jnp.asarray(t), jnp.asarray(x0), z0, theta0)
        params, cost, _, _ = _icp(model, method, params, coarse @ upright.T, whitening, SHORTLIST_ROUNDS,
                                  steps=SHORTLIST_STEPS)
        # Chosen by the fit's own objective, prior included: a wrong placement of a partial
        # scan can fit its points nearly as well, but only as a body nobody has.
        cost += PRIOR**2 * float(jnp.sum((whitening @ params[2]) ** 2) + jnp.sum(params[3] ** 2)) / len(coarse)
        if best is None or cost < best[0]:
            best = (cost, params, upright)
    _, params, upright = best
    sub = sub @ upright.T

    # Full fit: pose and shape, re-pairing each round.
    params, _, converged, change = _icp(model, method, params, sub, whitening, rounds, start=SHORTLIST_ROUNDS)
    idx, n, dist, plane = _pair(model, method, params, sub)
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
    fitted = body(model, method, jnp.asarray(x), jnp.asarray(z), jnp.asarray(theta))
    rot = np.asarray(_rotation(jnp.asarray(w)), np.float64) @ upright  # scan -> model frame, all of it
    dense = even_subsample(points, CONFORM_POINTS, rng) @ rot.T + np.asarray(t, np.float64)
    if conform_surface:
        fitted, _ = conform(np.asarray(fitted, np.float64), faces, dense, pad_to=int(1.05 * CONFORM_POINTS))
        fitted = jnp.asarray(fitted, jnp.float32)
    # Measured in the training pose, as a tape measures a person standing so: arms turned back.
    standing = unarticulate(fitted, model.arm_shares, model.shoulder_rings @ body(model, method, x, z), theta)
    values = np.asarray(measure(model.definition, standing))
    check_is_body(model, x, values, np.asarray(fitted, np.float64),
                  sub @ np.asarray(_rotation(jnp.asarray(w)), np.float64).T + t)
    seen = check_seen(np.asarray(fitted, np.float64), faces, dense)
    terms = posterior_terms(model, method, x, z, theta, np.asarray(whitening, np.float64),
                            sub[inliers] @ np.asarray(_rotation(jnp.asarray(w))).T + t, idx[inliers],
                            n[inliers], plane[inliers],
                            unseen_shares(model.definition, np.asarray(fitted), dense, seen), pad_to=_bucket(len(sub)))
    unc = measurement_std(terms, *calibration(model.sex))
    scan_frame = (np.asarray(fitted, np.float64) - t) @ rot + offset  # inverse rigid motion, back to the scan
    fit = ScanFit(
        measurements={k: float(v) for k, v in zip(MEASUREMENT_NAMES, values)},
        uncertainty={k: float(v) for k, v in zip(MEASUREMENT_NAMES, unc)},
        vertices=scan_frame, faces=np.asarray(model.faces), residual_mm=residual_mm,
        inlier_fraction=float(inliers.mean()), rotation=rot, translation=np.asarray(t, np.float64) - rot @ offset,
        converged=bool(converged), arm_rotation=np.asarray(theta, np.float64), posterior_terms=terms,
    )
    return fit


def _icp(model, method, params, points, whitening, rounds, start=0, steps=STEPS_PER_ROUND):
    """ICP rounds from params: re-pair, reweight, solve. Returns (params, robust cost, converged, last change).

    The prior and the robust kernel start wide and halve each round (to PRIOR and
    HUBER_M). Each round takes at most ``steps`` Levenberg-Marquardt steps (the
    pairing changes after it, so solving a round's problem exactly is wasted); once the
    robust cost settles (relative change between rounds at most SETTLED) with the
    prior at PRIOR, a last, longer solve polishes that pairing. Converged is that
    test: the cost settled, and the last solve ended with a finite answer (successful,
    or at its step limit: float32 rarely meets rtol exactly, and the pairing, not the
    solve, is what the rounds converge). ``last change`` is the relative change the
    test saw last. ``start``: the round the schedule starts at (a fit that goes on
    from a shorter one).
    """
    size = _bucket(len(points))
    pts = jnp.asarray(_pad(points, size), jnp.float32)
    ring = shoulder_rows(model, method)
    arms = arm_visibility(model)  # host arrays, once: nothing leaves the device for them inside the loop
    converged, prev, change = False, np.inf, np.inf
    for k in range(start, start + rounds):
        idx, n, dist, plane = _pair(model, method, params, points)
        cost = float(np.mean(np.minimum(plane, HUBER_M) ** 2))
        prior = max(PRIOR, PRIOR_START * 0.5**k)
        change = abs(prev - cost) / prev if np.isfinite(prev) and prev > 0 else np.inf
        settled = k >= start + 2 and prior == PRIOR and change <= SETTLED
        prev = cost
        wts = jnp.asarray(_pad(_huber_weights(plane, max(HUBER_M, HUBER_START * 0.5**k)), size), jnp.float32)
        sol = _solve(paired(model, method, _pad(idx, size), ring), params, pts, jnp.asarray(_pad(n, size), jnp.float32),
                     jnp.concatenate([wts, jnp.repeat(wts, 3)]), whitening, jnp.float32(prior),
                     jnp.asarray(arm_pose_priors(arms, idx, dist), jnp.float32),
                     FINAL_STEPS if settled else steps)
        params = sol.value
        if settled:
            ended = sol.result in (optx.RESULTS.successful, optx.RESULTS.nonlinear_max_steps_reached)
            converged = bool(ended) and all(bool(jnp.all(jnp.isfinite(p))) for p in params)
            break
    _, _, _, plane = _pair(model, method, params, points)
    return params, float(np.mean(np.minimum(plane, HUBER_M) ** 2)), converged, float(change)
