"""The inverse fit's ICP rounds: pair each scan point with the body, weigh it robustly, solve.

Each round re-pairs every scan point p_i with its nearest body vertex j_i
(normal n_i), sets robust (Huber) weights from the current residuals, and
solves the weighted least-squares problem of :mod:`jaxbody.inverse.residual`
with Optimistix's Levenberg-Marquardt. The prior and the robust kernel start
wide and narrow round by round (far from the answer every pair is an outlier
of a 1 cm kernel, and one unconstrained step lands on extreme bodies). Point
counts are padded to fixed sizes (:func:`bucket`), so one process compiles once.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx
from scipy.spatial import cKDTree

from jaxbody.data.mesh_graph import vertex_normals
from jaxbody.deformation.articulation import rotation_matrix as _rotation
from jaxbody.inverse.body import body, paired
from jaxbody.inverse.residual import limb_pose_priors, limb_visibility, make_residuals
from jaxbody.inverse.skeleton import posed

__all__ = ["icp", "pair", "bucket", "pad", "HUBER_M", "PRIOR", "SETTLED", "RIGID_POINTS", "COARSE_POINTS",
           "MAX_POINTS"]

HUBER_M = 0.01  # residuals beyond 1 cm count linearly
# Graduated robustness: far from the answer nearly every pair is beyond 1 cm, and a
# 1 cm kernel would flatten them all; the kernel starts wide and narrows.
HUBER_START = 0.04
PRIOR = 0.005  # weight of the population prior x^T C^-1 x + ||z||^2, in metres-equivalent residual units
PRIOR_START = 0.2  # the first rounds start stiff and halve the prior weight each round down to PRIOR
PAD = 64  # scan point counts are padded to a multiple of this with zero-weight points
STEPS_PER_ROUND = 8
FINAL_STEPS = 30
SETTLED = 1e-2  # the ICP loop has converged when its robust cost changes by at most this share between rounds
# The thinned point counts of the fit's stages (jaxbody.inverse.fit), which bucket() pads to.
MAX_POINTS = 2500
COARSE_POINTS = 600
RIGID_POINTS = 300  # of the rigid search's many starts


@eqx.filter_jit
def _solve(sk, paired, params, points, normals, weights, whitening, prior, pose_prior, max_steps):
    # Normal equations by Cholesky: the residual has ~4 P rows and ~110 columns, and XLA's QR of
    # that is ten times the cost of forming and factoring the 110 x 110 Gram matrix.
    residuals = make_residuals(sk, paired, points, normals, weights, whitening, prior, pose_prior)
    solver = optx.LevenbergMarquardt(rtol=1e-5, atol=1e-7, linear_solver=lx.Normal(lx.Cholesky()))
    return optx.least_squares(residuals, solver, params, max_steps=max_steps, throw=False)


@eqx.filter_jit
def _posed_body(model, method, sk, params):
    w, t, x, z, theta = params
    return posed(sk, body(model, method, x, z), theta), _rotation(w), t


def pair(model, method, sk, params, points):
    """Each scan point (P, 3) paired with its nearest body vertex at params, the body posed by skeleton ``sk``:
    (idx, normals there, distance, point-to-plane distance), metres, the points moved by the params' rigid motion
    first."""
    v, rot, t = (np.asarray(a) for a in _posed_body(model, method, sk, params))
    n = vertex_normals(v, np.asarray(model.faces)).astype(np.float32)
    q = points @ rot.T + t
    dist, idx = cKDTree(v).query(q)
    plane = np.abs(np.sum((q - v[idx]) * n[idx], axis=1))
    return idx, n[idx], dist, plane


def bucket(n: int) -> int:
    """The padded size of n thinned points: the jitted solves see one shape for almost every scan.

    Thinning keeps within 5 % of its target, so a count up to 5 % over RIGID_POINTS,
    COARSE_POINTS or MAX_POINTS is padded to that bound (rounded up to a multiple of PAD).
    """
    bound = next((int(1.05 * m) for m in (RIGID_POINTS, COARSE_POINTS, MAX_POINTS) if n <= 1.05 * m), n)
    return -(-bound // PAD) * PAD


def pad(a, size):
    return np.concatenate([a, np.zeros((size - len(a), *a.shape[1:]), a.dtype)])


def _huber_weights(r, delta):
    return np.sqrt(np.minimum(1.0, delta / np.maximum(r, 1e-12)))


def icp(model, method, sk, heads, params, points, whitening, rounds, start=0, steps=STEPS_PER_ROUND):
    """ICP rounds from params (the body posed by skeleton ``sk``; ``heads``: the body's map at its joints,
    :func:`jaxbody.inverse.body.joint_rows`): re-pair, reweight, solve. Returns (params, robust cost, converged,
    last change).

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
    size = bucket(len(points))
    pts = jnp.asarray(pad(points, size), jnp.float32)
    visibility = limb_visibility(model, sk)  # host arrays, once: nothing leaves the device for them inside the loop
    converged, prev, change = False, np.inf, np.inf
    for k in range(start, start + rounds):
        idx, n, dist, plane = pair(model, method, sk, params, points)
        cost = float(np.mean(np.minimum(plane, HUBER_M) ** 2))
        prior = max(PRIOR, PRIOR_START * 0.5**k)
        change = abs(prev - cost) / prev if np.isfinite(prev) and prev > 0 else np.inf
        settled = k >= start + 2 and prior == PRIOR and change <= SETTLED
        prev = cost
        wts = jnp.asarray(pad(_huber_weights(plane, max(HUBER_M, HUBER_START * 0.5**k)), size), jnp.float32)
        sol = _solve(sk, paired(model, method, pad(idx, size), sk, heads), params, pts,
                     jnp.asarray(pad(n, size), jnp.float32),
                     jnp.concatenate([wts, jnp.repeat(wts, 3)]), whitening, jnp.float32(prior),
                     jnp.asarray(limb_pose_priors(visibility, idx, dist), jnp.float32),
                     FINAL_STEPS if settled else steps)
        params = sol.value
        if settled:
            ended = sol.result in (optx.RESULTS.successful, optx.RESULTS.nonlinear_max_steps_reached)
            converged = bool(ended) and all(bool(jnp.all(jnp.isfinite(p))) for p in params)
            break
    _, _, _, plane = pair(model, method, sk, params, points)
    return params, float(np.mean(np.minimum(plane, HUBER_M) ** 2)), converged, float(change)
