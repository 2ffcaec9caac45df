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
rigid search over the rotation about the vertical and a few depth offsets (the
best few distinct placements then get a short shape fit, and the best is
kept), with a wide robust kernel and a stiff prior that both narrow round by
round (far from the answer every pair is an outlier of a 1 cm
kernel, and one unconstrained step lands on extreme bodies).

Last, the fitted body is conformed to the scan surface along its normals
(:mod:`jaxbody.inverse.conform`): the model space cannot take every shape (a real
scan is not one of the training bodies), and a millimetre of offset on a
girth's loop is 6 mm of girth.

Outputs: the 19 measurements of the conformed body, the completed mesh (in the
scan's frame), the fit residual and a per-measurement uncertainty (Gauss-
Newton covariance of the model fit, propagated through the measurements'
Jacobian).
"""

from __future__ import annotations

import dataclasses
import itertools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from scipy.spatial import cKDTree

from jaxbody.data.mesh_graph import vertex_normals
from jaxbody.deformation.articulation import articulate_about
from jaxbody.deformation.articulation import rotation_matrix as _rotation
from jaxbody.errors import ConvergenceError
from jaxbody.inverse.body import body, paired, population_whitening, rows_body, shoulder_rows
from jaxbody.inverse.conform import conform
from jaxbody.inverse.is_body import check_is_body
from jaxbody.inverse.scan import ScanError, check_scan, even_subsample, upright_rotations
from jaxbody.inverse.uncertainty import measurement_uncertainty
from jaxbody.measurements.measure import measure
from jaxbody.measurements.names import MEASUREMENT_NAMES

__all__ = ["fit_scan", "ScanFit"]

HUBER_M = 0.01  # residuals beyond 1 cm count linearly
# Graduated robustness: far from the answer nearly every pair is beyond 1 cm, and a
# 1 cm kernel would flatten them all; the kernel starts wide and narrows.
COARSE_HUBER = (0.1, 0.05, 0.03, 0.02)
HUBER_START = 0.04
PRIOR = 0.005  # weight of the population prior x^T C^-1 x + ||z||^2, in metres-equivalent residual units
PRIOR_START = 0.2  # the first rounds start stiff and halve the prior weight each round down to PRIOR
POSE_PRIOR = 0.02  # weight of the arms' rotations (radians) about the shoulders, theta
TILT_PRIOR = 1.0  # weight of the tilt (rotation about the horizontal axes, radians) left once stood up
# A partial scan's centroid is not the body's: a front-only scan's lies ~10 cm ahead of
# it. The coarse search also tries the model shifted back and forth by these (metres).
DEPTH_OFFSETS = (-0.1, 0.0, 0.1)
SHORTLIST = 3  # distinct coarse placements fitted with shape before one is chosen
SHORTLIST_ROUNDS = 6
MAX_POINTS = 2500
COARSE_POINTS = 600
CONFORM_POINTS = 40000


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


@eqx.filter_jit
def _solve(paired, params, points, normals, weights, whitening, prior, max_steps):
    rows, shares, ring_rows, ring_weights = paired

    def residuals(y, _):
        w, t, x, z, theta = y
        q = points @ _rotation(w).T + t
        centres = ring_weights @ rows_body(ring_rows, x, z)
        d = q - articulate_about(rows_body(rows, x, z), shares, centres, theta)
        plane = jnp.sum(d * normals, axis=1)
        r = weights * jnp.concatenate([plane, 0.1 * d.ravel()])
        return jnp.concatenate([r, prior * (whitening @ x), prior * z, TILT_PRIOR * w[:2],
                                POSE_PRIOR * theta.ravel()])

    solver = optx.LevenbergMarquardt(rtol=1e-6, atol=1e-7)
    return optx.least_squares(residuals, solver, params, max_steps=max_steps, throw=False)


_rotations = jax.jit(jax.vmap(_rotation))


@eqx.filter_jit
def _solve_rigid(w, t, body, points, pairs, normals, weights, max_steps):
    """Levenberg-Marquardt on the pose alone of S starts at once (vmapped); the body is fixed."""
    def one(w, t, points, pairs, normals, weights):
        def residuals(y, _):
            w, t = y
            d = points @ _rotation(w).T + t - body[pairs]
            r = weights * jnp.concatenate([jnp.sum(d * normals, axis=1), 0.1 * d.ravel()])
            return jnp.concatenate([r, TILT_PRIOR * w[:2]])

        solver = optx.LevenbergMarquardt(rtol=1e-6, atol=1e-7)
        return optx.least_squares(residuals, solver, (w, t), max_steps=max_steps, throw=False).value

    return jax.vmap(one)(w, t, points, pairs, normals, weights)


def _pair(model, method, params, points):
    w, t, x, z, theta = (np.asarray(p) for p in params)
    v = np.asarray(body(model, method, jnp.asarray(x), jnp.asarray(z), jnp.asarray(theta)))
    n = vertex_normals(v, np.asarray(model.faces)).astype(np.float32)
    q = points @ np.asarray(_rotation(jnp.asarray(w))).T + np.asarray(t)
    dist, idx = cKDTree(v).query(q)
    plane = np.abs(np.sum((q - v[idx]) * n[idx], axis=1))
    return idx, n[idx], dist, plane


def _huber_weights(r, delta):
    return np.sqrt(np.minimum(1.0, delta / np.maximum(r, 1e-12)))


def fit_scan(model, points: np.ndarray, *, method: str = "rfe", n_yaw: int = 12, rounds: int = 40,
             seed: int = 0, conform_surface: bool = True) -> ScanFit:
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

    Raises:
        ScanError: a bad scan (see :func:`check_scan`), a fitted body that
            does not fit it, or a scan that is not a body
            (:func:`jaxbody.inverse.is_body.check_is_body`).
        ConvergenceError: the ICP loop ran out of rounds before settling.
    """
    check_scan(points)
    points = np.asarray(points, np.float64)
    faces = np.ascontiguousarray(np.asarray(model.faces, np.int32))
    z0 = jnp.zeros(model.residual_modes.shape[0], jnp.float32)
    theta0 = jnp.zeros((2, 3), jnp.float32)
    rng = np.random.default_rng(seed)
    sub = even_subsample(points, MAX_POINTS, rng)
    coarse = even_subsample(sub, COARSE_POINTS, rng)
    d = len(MEASUREMENT_NAMES)
    x0 = np.zeros(d, np.float32)
    whitening = jnp.asarray(population_whitening(model), jnp.float32)
    mean_v = np.asarray(body(model, method, jnp.asarray(x0)))
    centre = mean_v.mean(0)

    # Coarse search over the rotation about the vertical and the depth offsets, for
    # each way of standing the scan up: the mean body moved rigidly, every start in
    # one batched solve per robust kernel width.
    combos = list(itertools.product(upright_rotations(sub), range(n_yaw), DEPTH_OFFSETS))
    stood = np.stack([coarse @ u.T for u, _, _ in combos]).astype(np.float32)  # (S, P, 3)
    w = np.array([[0.0, 0.0, 2 * np.pi * k / n_yaw] for _, k, _ in combos], np.float32)
    r = np.asarray(_rotations(jnp.asarray(w)))
    t = (centre - np.einsum("sj,sij->si", stood.mean(1), r) + np.array([[0.0, depth, 0.0] for *_, depth in combos]))
    w, t = jnp.asarray(w), jnp.asarray(t, jnp.float32)
    tree, normals = cKDTree(mean_v), vertex_normals(mean_v, faces).astype(np.float32)
    for delta in (*COARSE_HUBER, None):
        q = np.einsum("spj,sij->spi", stood, np.asarray(_rotations(w))) + np.asarray(t)[:, None]
        idx = tree.query(q)[1]
        plane = np.abs(np.sum((q - mean_v[idx]) * normals[idx], axis=2))
        if delta is None:  # scored after the last solve
            break
        wts = _huber_weights(plane, delta)
        weights = jnp.asarray(np.concatenate([wts, np.repeat(wts, 3, axis=1)], axis=1), jnp.float32)
        w, t = _solve_rigid(w, t, jnp.asarray(mean_v), jnp.asarray(stood), jnp.asarray(idx),
                            jnp.asarray(normals[idx]), weights, 30)
    costs = np.mean(np.minimum(plane, COARSE_HUBER[-1]) ** 2, axis=1)
    starts = [(float(cost), (w[s], t[s], jnp.asarray(x0), z0, theta0), combo[0])
              for s, (cost, combo) in enumerate(zip(costs, combos))]

    # A rigid mean body cannot always tell a body's front from its back; the best
    # few distinct placements are fitted with shape, on the coarse points, and the
    # one that fits best is kept.
    best = None
    for _, params, upright in _distinct(starts, SHORTLIST):
        params, cost, _ = _icp(model, method, params, coarse @ upright.T, whitening, SHORTLIST_ROUNDS)
        if best is None or cost < best[0]:
            best = (cost, params, upright)
    _, params, upright = best
    sub = sub @ upright.T

    # Full fit: pose and shape, re-pairing each round.
    params, _, converged = _icp(model, method, params, sub, whitening, rounds)
    idx, n, dist, plane = _pair(model, method, params, sub)
    w, t, x, z, theta = (np.asarray(p) for p in params)
    inliers = plane < 3 * HUBER_M
    residual_mm = float(np.sqrt(np.mean(plane[inliers] ** 2)) * 1000) if inliers.any() else float("inf")

    if not converged:
        raise ConvergenceError("fit_scan", residual_mm, 15.0,
                               f"{rounds} ICP rounds without the robust cost settling; residual in mm over the "
                               f"{100 * inliers.mean():.0f} % of points within 3 cm. The scan may not be a body in "
                               "the model's pose (standing, arms lowered), or it is of another sex")
    if inliers.mean() < 0.5 or residual_mm > 15.0:
        raise ScanError(
            f"the fitted body does not fit the scan ({100 * inliers.mean():.0f} % of points within 3 cm, residual "
            f"{residual_mm:.1f} mm): the scan may not be a body in the model's pose (standing, arms lowered), or "
            "it is of another sex"
        )
    fitted = body(model, method, jnp.asarray(x), jnp.asarray(z), jnp.asarray(theta))
    rot = np.asarray(_rotation(jnp.asarray(w)), np.float64) @ upright  # scan -> model frame, all of it
    if conform_surface:
        dense = even_subsample(points, CONFORM_POINTS, rng) @ rot.T + np.asarray(t, np.float64)
        fitted, _ = conform(np.asarray(fitted, np.float64), faces, dense)
        fitted = jnp.asarray(fitted, jnp.float32)
    values = np.asarray(measure(model.definition, fitted))
    check_is_body(model, x, values, np.asarray(fitted, np.float64),
                  sub @ np.asarray(_rotation(jnp.asarray(w)), np.float64).T + t)
    unc = measurement_uncertainty(model, method, x, z, theta, np.asarray(whitening, np.float64),
                                  sub[inliers] @ np.asarray(_rotation(jnp.asarray(w))).T + t, idx[inliers],
                                  n[inliers], plane[inliers], PRIOR)
    scan_frame = (np.asarray(fitted, np.float64) - t) @ rot  # inverse rigid motion
    fit = ScanFit(
        measurements={k: float(v) for k, v in zip(MEASUREMENT_NAMES, values)},
        uncertainty={k: float(v) for k, v in zip(MEASUREMENT_NAMES, unc)},
        vertices=scan_frame, faces=np.asarray(model.faces), residual_mm=residual_mm,
        inlier_fraction=float(inliers.mean()), rotation=rot, translation=np.asarray(t, np.float64),
        converged=bool(converged), arm_rotation=np.asarray(theta, np.float64),
    )
    return fit


def _icp(model, method, params, points, whitening, rounds):
    """ICP rounds from params: re-pair, reweight, solve. Returns (params, robust cost, converged).

    The prior and the robust kernel start wide and halve each round (to PRIOR and
    HUBER_M). Converged: the robust cost stops falling (relative change below 1 %)
    between re-pairings once the prior is at PRIOR, with a successful inner solve.
    """
    pts = jnp.asarray(points, jnp.float32)
    ring = shoulder_rows(model, method)
    converged, prev, ok = False, np.inf, False
    for k in range(rounds):
        idx, n, dist, plane = _pair(model, method, params, points)
        cost = float(np.mean(np.minimum(plane, HUBER_M) ** 2))
        prior = max(PRIOR, PRIOR_START * 0.5**k)
        if k >= 2 and prior == PRIOR and abs(prev - cost) <= 1e-2 * prev:
            converged = bool(ok)
            break
        prev = cost
        wts = jnp.asarray(_huber_weights(plane, max(HUBER_M, HUBER_START * 0.5**k)), jnp.float32)
        sol = _solve(paired(model, method, idx, ring), params, pts, jnp.asarray(n, jnp.float32),
                     jnp.concatenate([wts, jnp.repeat(wts, 3)]), whitening, jnp.float32(prior), 60)
        params, ok = sol.value, sol.result == optx.RESULTS.successful
    else:
        _, _, _, plane = _pair(model, method, params, points)
        cost = float(np.mean(np.minimum(plane, HUBER_M) ** 2))
    return params, cost, converged


def _distinct(starts, k):
    """The k lowest-cost starts whose rotations differ pairwise by more than 90 degrees."""
    def rotation(start):
        return np.asarray(_rotation(start[1][0]), np.float64) @ start[2]

    chosen = []
    for start in sorted(starts, key=lambda s: s[0]):
        r = rotation(start)
        if all(np.trace(r @ rotation(c).T) < 1.0 for c in chosen):  # angle > 90 deg: trace < 1 + 2 cos 90
            chosen.append(start)
        if len(chosen) == k:
            break
    return chosen


