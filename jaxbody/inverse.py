"""Inverse mode: measurements and a complete body from a scan or partial mesh.

The scan (points, any topology, holes, noise, arbitrary placement, metres) is
brought into the model's frame by a rigid motion (rotation vector w,
translation t), and the model body v(x, z, theta) = A(x @ linear + offset +
z @ modes; theta) (affine in the 19 standardized features x, plus the
population's residual shape modes of :mod:`jaxbody.residual`, z their
coefficients in population standard deviations, with each arm then turned
about its shoulder by rotation vector theta_s, :mod:`jaxbody.articulation`:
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
(:mod:`jaxbody.conform`): the model space cannot take every shape (a real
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

from jaxbody.articulation import articulate, articulate_about
from jaxbody.articulation import rotation_matrix as _rotation
from jaxbody.conform import conform, vertex_normals
from jaxbody.measure import MEASUREMENT_NAMES, measure
from jaxbody.model import BodyModel

__all__ = ["fit_scan", "ScanFit", "ScanError", "check_scan", "upright_rotations"]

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
UPRIGHT_ANGLE = 30.0  # degrees: a scan whose longest axis is this close to z keeps its own vertical
SHORTLIST = 3  # distinct coarse placements fitted with shape before one is chosen
SHORTLIST_ROUNDS = 6
MAX_POINTS = 2500
COARSE_POINTS = 600
CONFORM_POINTS = 40000


class ScanError(ValueError):
    """The scan cannot be fitted (empty, degenerate, wrong scale) or the fit did not converge."""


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


def check_scan(points: np.ndarray) -> None:
    """Reject empty, degenerate and wrongly scaled scans with a message that says how to fix them."""
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ScanError(f"scan points must have shape (N, 3), got {p.shape}")
    if len(p) < 200:
        raise ScanError(f"the scan has {len(p)} points; at least 200 are needed to fit a body")
    if not np.isfinite(p).all():
        raise ScanError("the scan has NaN or infinite coordinates")
    extent = float(np.max(p.max(0) - p.min(0)))
    sv = np.linalg.svd(p - p.mean(0), compute_uv=False)
    if sv[2] < 1e-3 * sv[0]:
        raise ScanError("the scan is degenerate (its points lie on a line or a plane): nothing to fit")
    if extent > 3.0:
        for factor, unit in ((1000.0, "millimetres"), (100.0, "centimetres")):
            if 0.5 <= extent / factor <= 3.0:
                raise ScanError(f"the scan is {extent:.0f} units across: it looks like it is in {unit}. jaxbody "
                                f"scans are in metres: scale it by 1/{factor:.0f} (CLI: --scan-units "
                                f"{'mm' if factor == 1000 else 'cm'})")
        raise ScanError(f"the scan is {extent:.1f} m across, too large for a body; check its units")
    if extent < 0.3:
        raise ScanError(f"the scan is only {extent:.2f} m across: too small for a body (wrong units?)")


def _body(model, method, x, z=None, theta=None):
    mm = model.methods[method]
    v = (x @ mm.linear + mm.offset).reshape(-1, 3)
    if z is not None:
        v = v + jnp.tensordot(z, model.residual_modes, axes=1)
    return v if theta is None else articulate(v, model.arm_shares, model.shoulder_rings, theta)


def _rows(model, method, idx):
    """The body's affine map restricted to vertices idx: (D, n, 3), (n, 3), (K, n, 3)."""
    mm = model.methods[method]
    idx = jnp.asarray(idx)
    return (mm.linear.reshape(mm.linear.shape[0], -1, 3)[:, idx], mm.offset.reshape(-1, 3)[idx],
            model.residual_modes[:, idx])


def _rows_body(rows, x, z):
    linear, offset, modes = rows
    return jnp.einsum("d,dnk->nk", x, linear) + offset + jnp.tensordot(z, modes, axes=1)


def _ring(model, method):
    """The body's map and ring weights at the shoulder-ring vertices only (they do not change with the pairing)."""
    ring = jnp.asarray(np.nonzero(np.asarray(model.shoulder_rings).sum(0) > 0)[0])
    return _rows(model, method, ring), model.shoulder_rings[:, ring]


def _paired(model, method, pairs, ring):
    """What a solve needs of the body: its map at the paired vertices and at the shoulder rings.

    Evaluating the body at the few thousand paired vertices instead of all of them
    makes each Levenberg-Marquardt step several times cheaper.
    """
    return (_rows(model, method, pairs), model.arm_shares[:, jnp.asarray(pairs)], *ring)


@eqx.filter_jit
def _solve(paired, params, points, normals, weights, whitening, prior, max_steps):
    rows, shares, ring_rows, ring_weights = paired

    def residuals(y, _):
        w, t, x, z, theta = y
        q = points @ _rotation(w).T + t
        centres = ring_weights @ _rows_body(ring_rows, x, z)
        d = q - articulate_about(_rows_body(rows, x, z), shares, centres, theta)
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
    v = np.asarray(_body(model, method, jnp.asarray(x), jnp.asarray(z), jnp.asarray(theta)))
    n = vertex_normals(v, np.asarray(model.faces)).astype(np.float32)
    q = points @ np.asarray(_rotation(jnp.asarray(w))).T + np.asarray(t)
    dist, idx = cKDTree(v).query(q)
    plane = np.abs(np.sum((q - v[idx]) * n[idx], axis=1))
    return idx, n[idx], dist, plane


def even_subsample(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """About n of the points, spread evenly over the scan: one per cell of a voxel grid.

    Scans and meshes are sampled unevenly (a body mesh has most of its vertices
    on the face and hands); a random subset would give those regions most of
    the fit's weight. The cell size is found by bisection so that about n cells
    are occupied; each keeps one of its points at random.
    """
    if len(points) <= n:
        return points
    order = rng.permutation(len(points))
    p = points[order]
    lo, hi = 1e-4, float(np.max(p.max(0) - p.min(0)))
    for _ in range(30):
        h = np.sqrt(lo * hi)
        _, first = np.unique(np.floor((p - p.min(0)) / h).astype(np.int64), axis=0, return_index=True)
        if len(first) > n:
            lo = h
        else:
            hi = h
        if abs(len(first) - n) <= 0.05 * n:
            break
    return p[np.sort(first)]


def population_whitening(model: BodyModel) -> np.ndarray:
    """(19, 19) P with ||P x||^2 = x^T C^-1 x, C the covariance of the training bodies' standardized features.

    The measurements are strongly correlated (a taller body has longer legs), so
    an isotropic prior on x would let the fit reach combinations no body has.
    """
    from jaxbody.reshape import features_of

    x = np.asarray(features_of(model, model.train_measurements), np.float64)
    c = np.cov(x, rowvar=False) + 1e-6 * np.eye(x.shape[1])
    return np.linalg.inv(np.linalg.cholesky(c))


def upright_rotations(points: np.ndarray) -> list[np.ndarray]:
    """Two rotations (3, 3) that may stand the scan up in the model's frame (z up).

    A standing body's longest principal axis is its height, but head and feet
    cannot be told apart from the axis alone: the axis is turned onto z both
    ways and the fit keeps whichever fits better. A scan whose axis is already
    within UPRIGHT_ANGLE of z keeps its own vertical (the principal axis of a
    cropped scan need not be exactly vertical) and is only also tried upside down.
    """
    c = np.asarray(points, np.float64)
    c = c - c.mean(0)
    axis = np.linalg.svd(c, full_matrices=False)[2][0]
    if abs(axis[2]) >= np.cos(np.radians(UPRIGHT_ANGLE)):
        return [np.eye(3), np.diag([1.0, -1.0, -1.0])]  # as given, and turned over about x
    return [_align(sign * axis, np.array([0.0, 0.0, 1.0])) for sign in (1.0, -1.0)]


def _align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation taking unit vector a onto unit vector b, about their common normal (a != -b)."""
    v, cos = np.cross(a, b), float(a @ b)
    k = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + k + k @ k / (1.0 + cos)


def _huber_weights(r, delta):
    return np.sqrt(np.minimum(1.0, delta / np.maximum(r, 1e-12)))


def fit_scan(model: BodyModel, points: np.ndarray, *, method: str = "rfe", n_yaw: int = 12, rounds: int = 40,
             seed: int = 0, conform_surface: bool = True) -> ScanFit:
    """Fit the model to scan points; see the module docstring.

    Args:
        model: a trained model of the scan's sex.
        points: (N, 3) scan points in metres, in any placement (any rotation and
            translation); a mesh's vertices or points sampled on its surface.
        method: the model body fitted ("rfe", "spring" or "global"); the
            residual modes (the RFE body's) complete each of them.
        n_yaw: rotations about the vertical tried by the coarse search.
        rounds: most ICP rounds of the full fit.
        seed: of the scan's thinning.
        conform_surface: conform the fitted body to the scan before measuring.

    Raises:
        ScanError: a bad scan (see :func:`check_scan`) or a fit that did not
            converge or does not fit the scan.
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
    mean_v = np.asarray(_body(model, method, jnp.asarray(x0)))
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

    body = _body(model, method, jnp.asarray(x), jnp.asarray(z), jnp.asarray(theta))
    rot = np.asarray(_rotation(jnp.asarray(w)), np.float64) @ upright  # scan -> model frame, all of it
    if conform_surface:
        dense = even_subsample(points, CONFORM_POINTS, rng) @ rot.T + np.asarray(t, np.float64)
        body, _ = conform(np.asarray(body, np.float64), faces, dense)
        body = jnp.asarray(body, jnp.float32)
    values = np.asarray(measure(model.definition, body))
    unc = _uncertainty(model, method, x, z, theta, np.asarray(whitening, np.float64),
                       sub[inliers] @ np.asarray(_rotation(jnp.asarray(w))).T + t, idx[inliers], n[inliers],
                       plane[inliers])
    scan_frame = (np.asarray(body, np.float64) - t) @ rot  # inverse rigid motion
    fit = ScanFit(
        measurements={k: float(v) for k, v in zip(MEASUREMENT_NAMES, values)},
        uncertainty={k: float(v) for k, v in zip(MEASUREMENT_NAMES, unc)},
        vertices=scan_frame, faces=np.asarray(model.faces), residual_mm=residual_mm,
        inlier_fraction=float(inliers.mean()), rotation=rot, translation=np.asarray(t, np.float64),
        converged=bool(converged), arm_rotation=np.asarray(theta, np.float64),
    )
    if not converged or inliers.mean() < 0.5 or residual_mm > 15.0:
        raise ScanError(
            f"the fit did not converge (converged={converged}, {100 * inliers.mean():.0f} % of points within "
            f"3 cm, residual {residual_mm:.1f} mm): the scan may not be a body in the model's pose (standing, "
            "arms lowered), or it is of another sex"
        )
    return fit


def _icp(model, method, params, points, whitening, rounds):
    """ICP rounds from params: re-pair, reweight, solve. Returns (params, robust cost, converged).

    The prior and the robust kernel start wide and halve each round (to PRIOR and
    HUBER_M). Converged: the robust cost stops falling (relative change below 1 %)
    between re-pairings once the prior is at PRIOR, with a successful inner solve.
    """
    pts = jnp.asarray(points, jnp.float32)
    ring = _ring(model, method)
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
        sol = _solve(_paired(model, method, idx, ring), params, pts, jnp.asarray(n, jnp.float32),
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


def _uncertainty(model, method, x, z, arms, whitening, q, idx, normals, plane):
    """One std per measurement from the Gauss-Newton covariance of (x, z) at the fit (arms held as fitted)."""
    idx, normals, q = jnp.asarray(idx), jnp.asarray(normals, jnp.float32), jnp.asarray(q, jnp.float32)
    theta = jnp.concatenate([jnp.asarray(x, jnp.float32), jnp.asarray(z, jnp.float32)])
    d = len(x)

    def body(th):
        return _body(model, method, th[:d], th[d:], jnp.asarray(arms, jnp.float32))

    def resid(th):
        return jnp.sum((q - body(th)[idx]) * normals, axis=1)

    j = np.asarray(jax.jacfwd(resid)(theta), np.float64)
    dof = max(len(plane) - len(theta), 1)
    sigma2 = float(np.sum(np.asarray(plane, np.float64) ** 2) / dof)
    prior = np.eye(len(theta))
    prior[:d, :d] = whitening.T @ whitening  # the fit's own prior: x^T C^-1 x + ||z||^2
    cov = sigma2 * np.linalg.inv(j.T @ j + PRIOR**2 * prior)
    dm = np.asarray(jax.jacfwd(lambda th: measure(model.definition, body(th)))(theta), np.float64)
    return np.sqrt(np.maximum(np.diag(dm @ cov @ dm.T), 0.0))
