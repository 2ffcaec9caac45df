"""How sure the inverse fit is of each measurement: a posterior over the body, and the model's own mismatch.

Three variances are added per measurement:

1. The body's: the Laplace posterior of the fitted features and residual
   modes theta = (x, z),

       cov = (J^T J / (kappa sigma^2) + P)^-1,

   J the Jacobian of the point-to-plane residuals at the fit, sigma^2 their
   variance, P the population prior's precision in population units (x^T C^-1
   x + ||z||^2). kappa > 1 because neighbouring residuals are not independent
   (a shape error moves a whole patch of them together). Where the scan has no
   points J has no rows, so there the posterior is the population's own
   spread: a part the scan does not show is as uncertain as people vary. The
   covariance is pushed through the Jacobian of the 19 measurements, and
   counts for the share of each path the scan does not show: where it shows
   it, the measurement is taken on the scan (:mod:`jaxbody.inverse.on_scan`).
2. The model's own mismatch: a floor (what the fit gets wrong even where the
   body is seen: the shape space, the conforming, the measurement paths on a
   noisy surface) plus, per measurement, a term in the share of its path the
   scan does not show (``unseen``, :func:`unseen_shares`): there the fitted
   body is the population's guess, not the person.

3. What the model cannot take: a scan of a body from outside the model's
   population (another body model, a real person) leaves a residual beyond
   what the scanner's noise leaves on the model's own bodies (RESIDUAL_REFERENCE);
   the excess times a per-measurement mismatch term adds to the variance.

kappa, the floors and the unseen terms are fitted on held-out bodies (other
than those the evaluation uses) by ``benchmarks/inverse_fit.py --calibrate``,
which writes ``jaxbody/inverse/calibration.npz`` (per sex); the mismatch terms
on warped SPRING means (another body model) by ``benchmarks/inverse_spring.py
--calibrate``, which writes ``jaxbody/inverse/mismatch.npz``. Without an entry
for the sex they are 1, 0, 0 and 0, and the figure is a lower bound.
"""

from __future__ import annotations

from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxbody.inverse.body import body
from jaxbody.inverse.skeleton import posed
from jaxbody.measurements.measure import measure

__all__ = ["posterior_terms", "measurement_std", "spread_left", "unseen_shares", "calibration", "mismatch",
           "CALIBRATION_FILE", "MISMATCH_FILE", "RESIDUAL_REFERENCE"]

PAD = 64
SEEN_DISTANCE = 0.015  # m: a path point with a scan point this close is seen
CALIBRATION_FILE = Path(__file__).with_name("calibration.npz")
MISMATCH_FILE = Path(__file__).with_name("mismatch.npz")
# mm: the fit's residual on held-out bodies of the model's own population scanned with 2 mm noise (2.1 to 2.2 mm);
# what a scan leaves beyond it is shape the model cannot take.
RESIDUAL_REFERENCE = 2.5


def calibration(sex: str) -> tuple[float, np.ndarray, np.ndarray]:
    """(kappa, floors (19,), unseen terms (19,), mm / kg) shipped for the sex; (1, zeros, zeros) without."""
    if CALIBRATION_FILE.exists():
        with np.load(CALIBRATION_FILE) as f:
            if f"kappa_{sex}" in f:
                return (float(f[f"kappa_{sex}"]), np.asarray(f[f"floor_{sex}"], np.float64),
                        np.asarray(f[f"unseen_{sex}"], np.float64))
    return 1.0, np.zeros(19), np.zeros(19)


def mismatch(sex: str) -> np.ndarray:
    """(19,) the mismatch terms shipped for the sex (mm, kg of error per mm of excess residual); zeros without.

    Fitted by ``benchmarks/inverse_spring.py --calibrate`` on warped SPRING means (another body model) other
    than those it reports, and written to ``jaxbody/inverse/mismatch.npz``.
    """
    if MISMATCH_FILE.exists():
        with np.load(MISMATCH_FILE) as f:
            if f"mismatch_{sex}" in f:
                return np.asarray(f[f"mismatch_{sex}"], np.float64)
    return np.zeros(19)


def measurement_std(terms: tuple, kappa: float, floor: np.ndarray, unseen_term: np.ndarray,
                    mismatch_term: np.ndarray | None = None) -> np.ndarray:
    """(19,) one std per measurement from :func:`posterior_terms`' terms and a calibration.

    The body's posterior counts only for the part of each path the scan does not
    show (``shown``, :mod:`jaxbody.inverse.on_scan`): the rest is measured on the scan.
    ``mismatch_term`` (19,) (:func:`mismatch`) times the fit's excess residual adds what a body the model
    cannot take costs.
    """
    data, prior, dm, unseen, shown, excess = terms
    cov = np.linalg.inv(data / kappa + prior)
    body = np.maximum(np.einsum("mi,ij,mj->m", dm, cov, dm), 0.0) * (1.0 - np.asarray(shown)) ** 2
    far = 0.0 if mismatch_term is None else (np.asarray(mismatch_term) * excess) ** 2
    return np.sqrt(body + np.asarray(floor) ** 2 + (np.asarray(unseen_term) * unseen) ** 2 + far)


def spread_left(terms: tuple, density: float = 1.0) -> float:
    """How much of people's spread the scan leaves in the body's lengths: per length, the std of the body's
    Laplace posterior (:func:`posterior_terms`, the fit's own residual variance; not divided by the calibration's
    kappa, as :func:`measurement_std` does) over the population's (the prior alone); the median over the 18
    lengths. 0: the scan fixes them; 1: it says nothing.

    density: the data term's weight; ``fit_scan`` counts a scan sparser than its point budget (MAX_POINTS) as if
    it had that many points (budget / points), so the figure judges what the scan covers and how well it fits,
    not how densely it was sampled (the threshold was chosen on scans thinned to the budget).

    Bodies placed rightly leave about 0.06 (the model's own) to 0.12 (another body model's, fitted worse); a strip
    fitted as the wrong side of a body fits its points worse and covers little, and leaves more
    (:func:`jaxbody.inverse.is_body.check_spread`, ``docs/scan_thresholds.md``).
    """
    data, prior, dm = (np.asarray(t, np.float64) for t in terms[:3])
    people = np.einsum("mi,ij,mj->m", dm, np.linalg.inv(prior), dm)
    body = np.einsum("mi,ij,mj->m", dm, np.linalg.inv(density * data + prior), dm)
    return float(np.median(np.sqrt(np.maximum(body, 0.0) / np.maximum(people, 1e-30))[1:]))  # [0]: the weight


def unseen_shares(definition, vertices: np.ndarray, points: np.ndarray, body_seen: float) -> np.ndarray:
    """(19,) the share of each measurement's path points (on the fitted body, metres) with no scan point near.

    The weight (a volume) and any measurement without path points take the
    body's unseen surface share, 1 - body_seen.
    """
    from scipy.spatial import cKDTree

    v = np.asarray(vertices, np.float64)
    pv, pw = np.asarray(definition.point_vertices), np.asarray(definition.point_weights)
    where = np.einsum("pk,pkj->pj", pw, v[pv])
    far = cKDTree(np.asarray(points, np.float64)).query(where, distance_upper_bound=SEEN_DISTANCE)[0] >= SEEN_DISTANCE
    which = np.asarray(definition.point_measurement)
    counts = np.bincount(which, minlength=19)
    share = np.bincount(which, weights=far.astype(np.float64), minlength=19) / np.maximum(counts, 1)
    share[counts == 0] = 1.0 - body_seen
    share[0] = 1.0 - body_seen
    return share


def posterior_terms(model, method, x, z, sk, pose, whitening, q, idx, normals, plane, unseen, shown, pad_to=0):
    """(J^T J / sigma^2, P, dm, unseen, shown, excess): the uncertainty's ingredients at the fit (the body posed
    by skeleton ``sk`` at ``pose``, its bones' rotation vectors, as fitted).

    q (n, 3) the inlier scan points in the model frame, idx their paired
    vertices, normals there, plane their point-to-plane distances (metres);
    ``pad_to``: padded with zero-weight points to at least this many (one
    compilation per size); unseen (19,) from :func:`unseen_shares`; shown (19,) the share of each
    measurement taken on the scan (:func:`jaxbody.inverse.on_scan.scan_offsets`; zeros for the body's own).
    excess (mm): the residual's RMS beyond RESIDUAL_REFERENCE, sqrt(max(0, rms^2 - reference^2)).
    """
    size = -(-max(len(idx), pad_to) // PAD) * PAD
    live = np.zeros(size, np.float32)
    live[: len(idx)] = 1.0
    j, dm = _jacobians(model, method, jnp.asarray(x, jnp.float32), jnp.asarray(z, jnp.float32), sk,
                       jnp.asarray(pose, jnp.float32), jnp.asarray(_pad(q, size), jnp.float32),
                       jnp.asarray(_pad(idx, size)), jnp.asarray(_pad(normals, size), jnp.float32), jnp.asarray(live))
    j, dm = np.asarray(j, np.float64), np.asarray(dm, np.float64)
    d = len(x)
    dof = max(len(plane) - j.shape[1], 1)
    sigma2 = max(float(np.sum(np.asarray(plane, np.float64) ** 2) / dof), 1e-12)
    prior = np.eye(j.shape[1])
    prior[:d, :d] = whitening.T @ whitening
    rms = 1000.0 * float(np.sqrt(np.mean(np.asarray(plane, np.float64) ** 2))) if len(plane) else 0.0
    excess = float(np.sqrt(max(rms**2 - RESIDUAL_REFERENCE**2, 0.0)))
    return j.T @ j / sigma2, prior, dm, np.asarray(unseen, np.float64), np.asarray(shown, np.float64), excess


def _pad(a, size):
    a = np.asarray(a)
    return np.concatenate([a, np.zeros((size - len(a), *a.shape[1:]), a.dtype)])


@eqx.filter_jit
def _jacobians(model, method, x, z, sk, pose, q, idx, normals, live):
    """The point-to-plane residuals' and the 19 measurements' Jacobians in theta = (x, z)."""
    theta = jnp.concatenate([x, z])
    d = x.shape[0]

    def body_of(th):
        return posed(sk, body(model, method, th[:d], th[d:]), pose)

    def resid(th):
        return live * jnp.sum((q - body_of(th)[idx]) * normals, axis=1)

    # The measurements are taken with the body turned back to the training pose (see fit_scan).
    standing = lambda th: measure(model.definition, body(model, method, th[:d], th[d:]))  # noqa: E731
    return jax.jacfwd(resid)(theta), jax.jacfwd(standing)(theta)
