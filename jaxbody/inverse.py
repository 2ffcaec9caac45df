"""Inverse mode: measurements and a complete body from a scan or partial mesh.

The scan (points, any topology, holes, noise, arbitrary placement, metres) is
brought into the model's frame by a rigid motion (rotation vector w,
translation t), and the model body v(x, c) = x @ linear + offset + S c (affine
in the 19 standardized features x, plus a small smooth residual: S the K
smoothest vibration modes of the mesh, c their (K, 3) coefficients) is fitted:

    min_{w, t, x, c}  sum_i rho( n_i . (R(w) p_i + t - v_{j_i}(x, c)) ) + lam ||x||^2 + mu ||c||^2

an ICP-style loop: each round re-pairs every scan point p_i with its nearest
body vertex j_i (normal n_i), sets robust (Huber) weights from the current
residuals, and solves the weighted least-squares problem with Optimistix's
Levenberg-Marquardt. It starts from the mean body after a coarse search over
the rotation about the vertical axis.

Outputs: the 19 measurements of the fitted body, the completed mesh (in the
scan's frame), the fit residual and a per-measurement uncertainty (Gauss-
Newton covariance of x, propagated through the measurements' Jacobian).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from scipy.spatial import cKDTree

from jaxbody.measure import MEASUREMENT_NAMES, measure
from jaxbody.model import BodyModel

__all__ = ["fit_scan", "ScanFit", "ScanError", "check_scan"]

HUBER_M = 0.01  # residuals beyond 1 cm count linearly
PRIOR = 0.005  # weight of ||x||^2 (x in population std), in metres-equivalent residual units
RESIDUAL_PRIOR = 0.005  # weight of ||c||^2 (a unit coefficient moves vertices ~1 cm)
N_MODES = 24
MAX_POINTS = 2500
COARSE_POINTS = 600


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


def _rotation(w):
    """Rodrigues: rotation matrix of rotation vector w (smooth at 0)."""
    theta2 = jnp.sum(w * w)
    theta = jnp.sqrt(theta2 + 1e-24)
    k = jnp.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    a = jnp.where(theta2 > 1e-12, jnp.sin(theta) / theta, 1.0 - theta2 / 6)
    b = jnp.where(theta2 > 1e-12, (1 - jnp.cos(theta)) / theta2, 0.5 - theta2 / 24)
    return jnp.eye(3) + a * k + b * (k @ k)


def _body(model, method, x, basis=None, c=None):
    mm = model.methods[method]
    v = (x @ mm.linear + mm.offset).reshape(-1, 3)
    return v if c is None else v + basis @ c


def _vertex_normals(v, faces):
    fn = jnp.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    n = jnp.zeros_like(v).at[faces.ravel()].add(jnp.repeat(fn, 3, axis=0))
    return n / (jnp.linalg.norm(n, axis=1, keepdims=True) + 1e-12)


@eqx.filter_jit
def _solve(model, method, basis, params, points, pairs, normals, weights, fit_shape, max_steps):
    def residuals(y, _):
        w, t, x, c = y
        if not fit_shape:  # the coarse search moves the pose only
            x, c = jax.lax.stop_gradient(x), jax.lax.stop_gradient(c)
        q = points @ _rotation(w).T + t
        d = q - _body(model, method, x, basis, c)[pairs]
        plane = jnp.sum(d * normals, axis=1)
        r = weights * jnp.concatenate([plane, 0.1 * d.ravel()])
        return jnp.concatenate([r, PRIOR * x, RESIDUAL_PRIOR * c.ravel()])

    solver = optx.LevenbergMarquardt(rtol=1e-6, atol=1e-7)
    return optx.least_squares(residuals, solver, params, max_steps=max_steps, throw=False)


def _pair(model, method, basis, params, points):
    w, t, x, c = (np.asarray(p) for p in params)
    v = np.asarray(_body(model, method, jnp.asarray(x), basis, jnp.asarray(c)))
    n = np.asarray(_vertex_normals(jnp.asarray(v), model.faces))
    q = points @ np.asarray(_rotation(jnp.asarray(w))).T + np.asarray(t)
    dist, idx = cKDTree(v).query(q)
    plane = np.abs(np.sum((q - v[idx]) * n[idx], axis=1))
    return idx, n[idx], dist, plane


def _huber_weights(r, delta):
    return np.sqrt(np.minimum(1.0, delta / np.maximum(r, 1e-12)))


def fit_scan(model: BodyModel, points: np.ndarray, *, method: str = "rfe", n_yaw: int = 12, rounds: int = 40,
             seed: int = 0) -> ScanFit:
    """Fit the model to scan points (metres, any placement); see the module docstring."""
    from jaxbody.refine import _basis_for

    check_scan(points)
    points = np.asarray(points, np.float64)
    faces = np.ascontiguousarray(np.asarray(model.faces, np.int32))
    basis = _basis_for(faces.tobytes(), len(faces), model.n_vertices, N_MODES)
    c0 = jnp.zeros((N_MODES, 3), jnp.float32)
    rng = np.random.default_rng(seed)
    sub = points[rng.choice(len(points), MAX_POINTS, replace=False)] if len(points) > MAX_POINTS else points
    pts = jnp.asarray(sub, jnp.float32)
    coarse = sub[rng.choice(len(sub), min(COARSE_POINTS, len(sub)), replace=False)]
    coarse_pts = jnp.asarray(coarse, jnp.float32)
    d = len(MEASUREMENT_NAMES)
    x0 = np.zeros(d, np.float32)
    mean_v = np.asarray(_body(model, method, jnp.asarray(x0)))
    centre = mean_v.mean(0)

    # Coarse search over the rotation about the vertical, rigid fit only.
    best = None
    for k in range(n_yaw):
        yaw = 2 * np.pi * k / n_yaw
        w = np.array([0.0, 0.0, yaw], np.float32)
        r = np.asarray(_rotation(jnp.asarray(w)))
        t = (centre - coarse.mean(0) @ r.T).astype(np.float32)
        params = (jnp.asarray(w), jnp.asarray(t), jnp.asarray(x0), c0)
        for _ in range(3):
            idx, n, dist, plane = _pair(model, method, basis, params, coarse)
            wts = jnp.asarray(_huber_weights(plane, HUBER_M), jnp.float32)
            sol = _solve(model, method, basis, params, coarse_pts, jnp.asarray(idx), jnp.asarray(n, jnp.float32),
                         jnp.concatenate([wts, jnp.repeat(wts, 3)]), False, 30)
            params = sol.value
        _, _, dist, plane = _pair(model, method, basis, params, coarse)
        cost = np.mean(np.minimum(plane, HUBER_M) ** 2)
        if best is None or cost < best[0]:
            best = (cost, params)
    params = best[1]

    # Full fit: pose and shape, re-pairing each round.
    # Converged: the robust cost stops falling (relative change below 1 %) between
    # re-pairings, with a successful inner solve.
    converged, prev, ok = False, np.inf, False
    for k in range(rounds):
        idx, n, dist, plane = _pair(model, method, basis, params, sub)
        cost = float(np.mean(np.minimum(plane, HUBER_M) ** 2))
        if k >= 2 and abs(prev - cost) <= 1e-2 * prev:
            converged = bool(ok)
            break
        prev = cost
        wts = jnp.asarray(_huber_weights(plane, HUBER_M), jnp.float32)
        sol = _solve(model, method, basis, params, pts, jnp.asarray(idx), jnp.asarray(n, jnp.float32),
                     jnp.concatenate([wts, jnp.repeat(wts, 3)]), True, 60)
        params, ok = sol.value, sol.result == optx.RESULTS.successful
    idx, n, dist, plane = _pair(model, method, basis, params, sub)
    w, t, x, c = (np.asarray(p) for p in params)
    inliers = plane < 3 * HUBER_M
    residual_mm = float(np.sqrt(np.mean(plane[inliers] ** 2)) * 1000) if inliers.any() else float("inf")

    body = _body(model, method, jnp.asarray(x), basis, jnp.asarray(c))
    values = np.asarray(measure(model.definition, body))
    unc = _uncertainty(model, method, basis, x, c, sub[inliers] @ np.asarray(_rotation(jnp.asarray(w))).T + t,
                       idx[inliers], n[inliers], plane[inliers])
    rot = np.asarray(_rotation(jnp.asarray(w)), np.float64)
    scan_frame = (np.asarray(body, np.float64) - t) @ rot  # inverse rigid motion
    fit = ScanFit(
        measurements={k: float(v) for k, v in zip(MEASUREMENT_NAMES, values)},
        uncertainty={k: float(v) for k, v in zip(MEASUREMENT_NAMES, unc)},
        vertices=scan_frame, faces=np.asarray(model.faces), residual_mm=residual_mm,
        inlier_fraction=float(inliers.mean()), rotation=rot, translation=np.asarray(t, np.float64),
        converged=bool(converged),
    )
    if not converged or inliers.mean() < 0.5 or residual_mm > 15.0:
        raise ScanError(
            f"the fit did not converge (converged={converged}, {100 * inliers.mean():.0f} % of points within "
            f"3 cm, residual {residual_mm:.1f} mm): the scan may not be a standing body in the model's pose, "
            "or it is of another sex"
        )
    return fit


def _uncertainty(model, method, basis, x, c, q, idx, normals, plane):
    """One std per measurement from the Gauss-Newton covariance of (x, c) at the fit."""
    idx, normals, q = jnp.asarray(idx), jnp.asarray(normals, jnp.float32), jnp.asarray(q, jnp.float32)
    theta = jnp.concatenate([jnp.asarray(x, jnp.float32), jnp.asarray(c, jnp.float32).ravel()])
    d = len(x)

    def body(th):
        return _body(model, method, th[:d], basis, th[d:].reshape(-1, 3))

    def resid(th):
        return jnp.sum((q - body(th)[idx]) * normals, axis=1)

    j = np.asarray(jax.jacfwd(resid)(theta), np.float64)
    dof = max(len(plane) - len(theta), 1)
    sigma2 = float(np.sum(np.asarray(plane, np.float64) ** 2) / dof)
    damping = np.concatenate([np.full(d, PRIOR**2), np.full(len(theta) - d, RESIDUAL_PRIOR**2)])
    cov = sigma2 * np.linalg.inv(j.T @ j + np.diag(damping))
    dm = np.asarray(jax.jacfwd(lambda th: measure(model.definition, body(th)))(theta), np.float64)
    return np.sqrt(np.maximum(np.diag(dm @ cov @ dm.T), 0.0))
