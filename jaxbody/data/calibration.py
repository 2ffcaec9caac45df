"""A population calibrated to real people: Anny's closest body to each real person.

For each row of a table of real people's 19 measurements (mm, kg), the Anny
parameters (5 phenotype sliders, the sex fixed, and the local changes of
:data:`jaxbody.data.synth.LOCAL_CHANGES`) whose body measures closest to it,
in units of the real standard deviation, with a ridge prior that keeps each
parameter near the design population's mean (in units of its spread):

    min_theta  sum_j e_j rho((m_j - f_j(theta)) / sigma_j) + PRIOR * |(theta - theta0) / s|^2,
    sliders in [0, 1] (weight in [0, WEIGHT_LIMIT]), local changes in [-LOCAL_LIMIT, LOCAL_LIMIT],
    and every body smooth (crease score <= CREASE_LIMIT).

rho is Huber's loss (quadratic up to HUBER std, then linear: a measurement
Anny cannot reach for a person does not bend the others) and e_j the
emphasis of each measurement (EMPHASIS: weight and height held tighter).
f is Anny's body measured with the shipped definition. It is smooth but not
linear, and costs a full Anny evaluation, so the fit is a quasi-Newton
(Broyden) method: every person's Jacobian starts as the least-squares linear
model of f over a design population drawn from the default distribution;
each round takes one regularized Gauss-Newton step per person, synthesizes
and measures every body, and updates each person's Jacobian by Broyden's
rank-one rule from the step it took and what it did. Bounds are kept by
clipping after each step. Each round is one batched Anny evaluation and one
batched measurement of all the people.

The weight slider may go past Anny's heaviest target (Anny extrapolates it
linearly; without it a third of the release's women sat at the slider's end
and the heaviest fifth were fitted about 21 kg light). Extrapolated far enough
a body crumples, so every body above 1 is checked each round with
:func:`jaxbody.data.creases.crease_scores` against Anny's mean body of the sex;
a creased body cuts its slider's excess over 1 (to SHRINK of it) as that
person's cap from then on, and a last pass cuts it until the body is smooth.

Three of Anny's local changes are left out of the fit (FIXED_CHANGES, held at
0): pushed to their bounds by it (the waist-to-hip distance on 40 % of the
men), they make a sharp step ring round the lower abdomen, just above the
crotch, and jagged thigh outlines that Anny's own bodies do not have
(``../shared/pictures/local_changes_off.png``: the ring goes with the local
changes). What Anny cannot then reach is the training bodies' correction's
(:mod:`jaxbody.training.correction`), a smooth displacement that adds no step.

Why per person, not sampled from the real distribution: the bodies then
carry the real people's joint distribution as it is (skewed weights, the
correlations of the table) rather than a Gaussian fitted to it, and each body
is Anny's answer to one real person.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from jaxbody.data import synth
from jaxbody.data.creases import CREASE_LIMIT, crease_scores

__all__ = ["CalibratedPopulation", "calibrate", "PRIOR", "LOCAL_LIMIT", "ROUNDS", "REPAIRS", "SHRINK",
           "FIXED_CHANGES"]

SHRINK = 0.8  # a creased body's weight-slider excess over 1 is cut to this share
REPAIRS = 12  # cuts in the last pass (0.8^12 = 7 % of the excess left); then the slider is 1
PRIOR = 0.005  # weight of the parameter prior, per parameter, against one std of misfit per measurement
LOCAL_LIMIT = 1.0  # local changes stay within Anny's own range
# Held at 0 (the module docstring): with them at their bounds the body grows a step ring above the crotch.
FIXED_CHANGES = ("measure-waisttohip-dist-incr", "stomach-pregnant-incr", "measure-upperleg-height-incr")
ROUNDS = 10
HUBER = 0.5  # real std: the misfit beyond which a measurement's pull stops growing
# Weight and height are what every user gives (and the paper's first two rows): they are held tighter.
EMPHASIS = np.array([10.0, 10.0] + [1.0] * 17)


class CalibratedPopulation(NamedTuple):
    """Anny parameters fitted to real people, row for row.

    Attributes:
        phenotype: (n, 6) sliders in synth.PHENOTYPES order.
        local: (n, L) local changes in synth.LOCAL_CHANGES order.
        fitted: (n, 19) what each fitted body measures (mm, kg).
        history: (rounds + 1,) mean absolute misfit in real std after each round (the last
            after the repair pass).
        crease: (n,) the crease score (jaxbody.data.creases) of each body whose weight slider
            is above 1, all <= CREASE_LIMIT; 0 for the others (inside Anny's range, not checked).
    """

    phenotype: np.ndarray
    local: np.ndarray
    fitted: np.ndarray
    history: np.ndarray
    crease: np.ndarray


def calibrate(sex: str, targets: np.ndarray, measure_bodies: Callable[[np.ndarray], np.ndarray], *,
              design: int = 1500, seed: int = 0, rounds: int = ROUNDS, progress: bool = False) -> CalibratedPopulation:
    """Fit one Anny body to each row of ``targets`` (n, 19), mm and kg.

    Args:
        sex: "female" or "male" (the gender slider is fixed to it).
        targets: real people's measurements.
        measure_bodies: (B, V, 3) vertices in metres -> (B, 19) measurements.
        design: bodies of the default distribution the linear model is fitted on.
        seed: of the design population.
        rounds: correction rounds (each one Anny evaluation of every person).
    """
    targets = np.asarray(targets, np.float64)
    if targets.ndim != 2 or targets.shape[1] != 19 or not np.isfinite(targets).all():
        raise ValueError(f"targets must be a finite (n, 19) table, got shape {targets.shape}")
    pheno0, local0 = synth.sample_parameters(sex, design, seed)
    theta_design = np.concatenate([pheno0[:, 1:], local0], axis=1)  # the gender slider is not fitted
    m_design = measure_bodies(synth.synthesize_parameters(sex, pheno0, local0, progress=progress).vertices)

    sigma = targets.std(0)
    centre, spread = theta_design.mean(0), np.maximum(theta_design.std(0), 1e-3)
    x = (theta_design - centre) / spread
    y = (m_design - m_design.mean(0)) / sigma
    coef, *_ = np.linalg.lstsq(np.column_stack([x, np.ones(len(x))]), y, rcond=None)
    a = coef[:-1].T  # (19, p): d(measurement / sigma) / d(theta / spread)

    low = np.concatenate([np.zeros(5), -LOCAL_LIMIT * np.ones(len(synth.LOCAL_CHANGES))])
    high = np.concatenate([np.ones(5), LOCAL_LIMIT * np.ones(len(synth.LOCAL_CHANGES))])
    w = synth.PHENOTYPES.index("weight") - 1  # theta leaves the gender slider out
    high[w] = synth.WEIGHT_LIMIT
    fixed = [5 + synth.LOCAL_CHANGES.index(name) for name in FIXED_CHANGES]
    low[fixed] = high[fixed] = 0.0
    centre[fixed] = 0.0
    high = np.tile(high, (len(targets), 1))  # per person: a creased body lowers its own weight cap
    gender = np.full((len(targets), 1), synth.FEMALE if sex == "female" else synth.MALE)
    faces, reference = synth.anny_faces(), synth.mean_body(sex)

    def bodies(t):
        v = synth.synthesize_parameters(sex, np.column_stack([gender[:len(t)], t[:, :5]]), t[:, 5:],
                                        progress=progress).vertices
        # Only extrapolated bodies are checked: inside Anny's range the body is Anny's own.
        crease = np.zeros(len(t))
        out = t[:, w] > 1
        if out.any():
            crease[out] = crease_scores(v[out], faces, reference)
        return measure_bodies(v), crease

    theta = np.tile(centre, (len(targets), 1))
    fitted, crease = bodies(theta)
    jac = np.broadcast_to(a, (len(targets),) + a.shape).copy()  # (n, 19, p), per person from here on
    eye = PRIOR * np.eye(a.shape[1])
    history = [np.abs((targets - fitted) / sigma).mean()]
    for _ in range(rounds):
        z = (theta - centre) / spread
        r = (targets - fitted) / sigma
        # Gauss-Newton step of the regularized problem with each person's Jacobian estimate.
        # Huber weights: a measurement Anny cannot reach for this person (beyond
        # HUBER std) pulls no harder than one HUBER off, so it does not bend the others.
        wt = np.minimum(1.0, HUBER / np.maximum(np.abs(r), 1e-12)) * EMPHASIS
        jt = np.swapaxes(jac * wt[:, :, None], 1, 2)
        step = np.linalg.solve(jt @ jac + eye, ((jt @ r[..., None])[..., 0] - PRIOR * z)[..., None])[..., 0]
        new_theta = np.clip(theta + step * spread, low, high)
        new_fitted, new_crease = bodies(new_theta)
        # Broyden's update: each person's Jacobian learns what the step it took really did.
        dz = (new_theta - theta) / spread
        dm = (new_fitted - fitted) / sigma
        miss = dm - (jac @ dz[..., None])[..., 0]
        jac += miss[:, :, None] * dz[:, None, :] / np.maximum((dz * dz).sum(1), 1e-12)[:, None, None]
        creased = new_crease > CREASE_LIMIT
        high[creased, w] = 1 + SHRINK * (new_theta[creased, w] - 1)
        theta, fitted, crease = new_theta, new_fitted, new_crease
        history.append(np.abs((targets - fitted) / sigma).mean())
    for k in range(REPAIRS + 1):
        creased = np.flatnonzero(crease > CREASE_LIMIT)
        if not len(creased):
            break
        theta[creased, w] = 1 + SHRINK * (theta[creased, w] - 1) if k < REPAIRS else 1.0
        fitted[creased], crease[creased] = bodies(theta[creased])
    history[-1] = np.abs((targets - fitted) / sigma).mean()
    return CalibratedPopulation(np.column_stack([gender, theta[:, :5]]), theta[:, 5:], fitted, np.array(history),
                                crease)
