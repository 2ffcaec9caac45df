"""The Imputer: multivariate imputation by chained equations (MICE), in JAX.

Each missing measurement is regressed linearly (with intercept) on all the
others, fitted on the training table plus the query row with its current
imputed values; the missing entries are updated one after another, and the
imputation is the sweep's fixed point. Known values are never altered.

The deterministic path starts at the conditional Gaussian mean of the missing
given the known, which is that fixed point (a query lying on every
regression's plane leaves the fits as they are, query row included), and
confirms it with one sweep; should a sweep still move it, Newton's method with
the training-only sweep's Jacobian (a linear map) finishes in a step or two,
whatever the table's conditioning. Each update is a Sherman-Morrison
correction of the training-only system, O(D^2); a run is jit-compiled and
vmap-ed over queries.

With ``draws=m``, each of m runs adds to every update a draw of the
regression's residual noise (MICE's "norm" predictive draw), all in one
vmapped call; the m completed rows are pooled with Rubin's rules: the
estimate is their mean and the spread sqrt((1 + 1/m) B), B the between-draw
variance (a single query's imputation has no within-draw variance).
"""

from __future__ import annotations

import numbers
import warnings
from typing import Mapping

import equinox as eqx
import jax
import numpy as np
from jaxtyping import Array, Float

from jaxbody.errors import ConvergenceError, PlausibilityWarning
from jaxbody.measurements.names import MEASUREMENT_NAMES
from jaxbody.measurements.plausibility import check_imputed, check_request
from jaxbody.measurements.request import query_rows
from jaxbody.model.chained_equations import solve_chained
from jaxbody.precision import device_array, float64

__all__ = ["Imputer", "Imputation", "as_table"]

D = len(MEASUREMENT_NAMES)
MAX_DRAWS = 1000  # MICE needs tens of draws; more only costs memory
MAX_DRAWN_ROWS = 2_000_000  # draws x queries in one call: 300 MB of float64 rows, tripled while running


def _check_filled(imputer, filled: np.ndarray, missing: np.ndarray) -> None:
    """The filled-in person judged as a whole (BMI, distance from the population): the request's own check sees
    only the given values, and a lone weight of 3 kg fills in a person of BMI 1."""
    check_imputed(filled, ~missing)
    if missing.any():
        try:
            check_request(imputer, np.where(missing.any(1, keepdims=True), filled, np.nan))
        except ValueError as e:
            raise ValueError(f"the person these values fill in is not a human body: {e}. Give more of the "
                             "measurements, or values nearer each other's") from None


def as_table(table) -> np.ndarray:
    """An (n, 19) float64 array from an array in MEASUREMENT_NAMES order or a {name: column} mapping."""
    if isinstance(table, Mapping):
        unknown = sorted(set(table) - set(MEASUREMENT_NAMES))
        missing = sorted(set(MEASUREMENT_NAMES) - set(table))
        if unknown or missing:
            raise ValueError(f"a table mapping needs exactly the 19 keys; unknown {unknown}, missing {missing}")
        table = np.column_stack([np.asarray(table[k], np.float64) for k in MEASUREMENT_NAMES])
    table = np.asarray(table, np.float64)
    if table.ndim != 2 or table.shape[1] != D:
        raise ValueError(f"a table must have shape (n, 19), got {table.shape}")
    return table


class Imputation(eqx.Module):
    """What :meth:`Imputer.impute` returns, whatever it was asked.

    values: (m, 19) mm and kg, the given values kept and the missing filled
    (m = 1 for one person's dict); spread: (m, 19) the multiple-imputation
    spread with ``draws``, else None; converged: whether the chained equations
    reached the tolerance (always True when it raises on failure); residual:
    the sweep's largest change at the answer, standardized units.
    """

    values: Float[np.ndarray, "m 19"]
    spread: Float[np.ndarray, "m 19"] | None
    converged: bool = eqx.field(static=True)
    residual: float = eqx.field(static=True)

    def as_dict(self, spread: bool = False) -> dict[str, float]:
        """One person's values (or, with spread=True, their spreads) as {name: value}."""
        a = self.spread if spread else self.values
        if a is None:
            raise ValueError("no spread: impute with draws=m (m >= 2) for one")
        if len(a) != 1:
            raise ValueError(f"as_dict is for one person; this imputation has {len(a)}: use .values")
        return {k: float(v) for k, v in zip(MEASUREMENT_NAMES, a[0])}


class Imputer(eqx.Module):
    """Chained-equation imputer fitted on a complete (n, 19) table (mm, kg).

    Its arrays are float64 device arrays, made once when it is built: the
    chained equations run in float64 (:mod:`jaxbody.precision`).

    Attributes:
        mean, std: (19,) per-measurement statistics of the table.
        gram: (20, 20) sum over rows of [z, 1][z, 1]^T, z the standardized row.
        inverses: (19, 20, 20) inverse of the system regressing variable j on
            the others (and the intercept), training rows only.
        n: number of rows.
    """

    mean: Float[Array, "19"]
    std: Float[Array, "19"]
    gram: Float[Array, "20 20"]
    inverses: Float[Array, "19 20 20"]
    n: int = eqx.field(static=True)

    @staticmethod
    def from_statistics(mean, std, corr, n: int) -> "Imputer":
        """The Imputer of a table known only by its statistics (mean, std (19,), correlation (19, 19), rows n).

        The chained equations are linear regressions, so a table's mean, std and
        correlation fix them: this is :meth:`fit` of any table with these
        statistics (std with ddof 0), e.g. the shipped real people's
        (:mod:`jaxbody.measurements.real_people`).
        """
        mean, std, corr = (np.asarray(a, np.float64) for a in (mean, std, corr))
        if mean.shape != (D,) or std.shape != (D,) or corr.shape != (D, D) or not (std > 0).all() or n < D + 2:
            raise ValueError(f"expected mean, std ({D},) with std > 0, correlation ({D}, {D}) and n >= {D + 2}")
        gram = np.zeros((D + 1, D + 1))
        gram[:D, :D] = n * corr  # sum of z z^T over standardized rows
        gram[D, D] = n  # the intercept column; sum of z is 0
        return Imputer._from_gram(mean, std, gram, n)

    @staticmethod
    def _from_gram(mean, std, gram, n) -> "Imputer":
        masks = 1.0 - np.eye(D + 1)[:D]  # (D, D + 1): every column but j
        systems = gram[None] * masks[:, :, None] * masks[:, None, :] + np.eye(D + 1)[None] * (1.0 - masks)[:, None]
        if np.linalg.cond(systems).max() > 1e12:
            raise ValueError("the table's columns are linearly dependent: each measurement must carry "
                             "information of its own; check the table's columns")
        with float64():  # device copies made once: a query is ~0.3 ms, the copies alone would be as much again
            return Imputer(*(device_array(a, np.float64) for a in (mean, std, gram, np.linalg.inv(systems))),
                           int(n))

    @staticmethod
    def from_gram(mean, std, gram, n: int) -> "Imputer":
        """The Imputer of a table known by its mean, std (19,), Gram matrix (20, 20) of standardized rows and the
        intercept, and its row count: what a model file stores."""
        mean, std, gram = (np.asarray(a, np.float64) for a in (mean, std, gram))
        if mean.shape != (D,) or std.shape != (D,) or gram.shape != (D + 1, D + 1) or not (std > 0).all():
            raise ValueError(f"expected mean, std ({D},) with std > 0 and a ({D + 1}, {D + 1}) Gram matrix")
        if not isinstance(n, (int, np.integer)) or n < D + 2:
            raise ValueError(f"the Imputer's table needs at least {D + 2} rows, got {n}")
        return Imputer._from_gram(mean, std, gram, int(n))

    @staticmethod
    def fit(table) -> "Imputer":
        t = as_table(table)
        if len(t) < D + 2:
            raise ValueError(f"fitting needs at least {D + 2} complete rows, got {len(t)}")
        if not np.isfinite(t).all():
            raise ValueError("the table has NaN or infinite entries: fit on complete rows only")
        mean, std = t.mean(0), t.std(0)
        if (std <= 0).any():
            constant = [MEASUREMENT_NAMES[i] for i in np.nonzero(std <= 0)[0]]
            raise ValueError(f"constant columns cannot be regressed: {constant}")
        z = np.column_stack([(t - mean) / std, np.ones(len(t))])
        corr = np.corrcoef(t, rowvar=False)
        dup = np.argwhere(np.triu(np.abs(corr) > 1 - 1e-9, 1))
        if len(dup):
            raise ValueError(f"the table's columns are linearly dependent ({MEASUREMENT_NAMES[dup[0][0]]} and "
                             f"{MEASUREMENT_NAMES[dup[0][1]]} are the same column up to scale): each measurement "
                             "must carry information of its own; check the table's columns")
        # Kept as float64 numpy: the chained equations run in float64 (see impute).
        return Imputer._from_gram(mean, std, z.T @ z, len(t))

    def impute(self, known, *, draws: int | None = None, seed: int = 0, max_iter: int = 50, tol: float = 1e-5,
               throw: bool = True, check: bool = True) -> Imputation:
        """Fill the missing measurements.

        Args:
            known: a dict {name: value} for one person, or an (m, 19) array with
                NaN for the unknowns (mm, kg).
            draws: None for the deterministic imputation; m >= 2 for m stochastic
                imputations pooled by Rubin's rules (the estimate and its spread).
            max_iter: most Newton steps on the chained equations' fixed point.
            tol: stop when the last Newton step and a sweep's change at the
                answer are both below tol, in standardized units (1e-5 is about
                1e-3 mm).
            check: judge the request (:mod:`jaxbody.measurements.plausibility`): an impossible
                one, or an imputed value that is not positive, raises ValueError;
                a far-fetched one warns (:class:`jaxbody.errors.PlausibilityWarning`).
            throw: a deterministic run that does not reach tol in max_iter steps
                raises :class:`ConvergenceError` (its residual in standardized
                units); with False the result's ``converged`` says so instead.

        Returns:
            An :class:`Imputation` (``.values`` (m, 19); ``.as_dict()`` for one person).

        The chained equations run in float64 (the float64 policy of
        :mod:`jaxbody.precision`): the measurements are highly correlated.
        """
        rows, _ = query_rows(known)
        if draws is not None and not (isinstance(draws, numbers.Integral) and not isinstance(draws, bool)
                                      and 2 <= draws <= MAX_DRAWS):
            raise ValueError(f"draws must be a whole number from 2 to {MAX_DRAWS} (Rubin's rules need 2), got {draws}")
        if draws is not None and draws * len(rows) > MAX_DRAWN_ROWS:
            raise ValueError(f"{draws} draws of {len(rows)} queries exceed {MAX_DRAWN_ROWS} rows: split the queries")
        for text in (check_request(self, rows) if check else []):  # one warning a far-fetched query, indexed
            warnings.warn(text, PlausibilityWarning, stacklevel=2)
        missing = np.isnan(rows)
        mean, std = np.asarray(self.mean), np.asarray(self.std)
        z = np.where(missing, 0.0, (rows - mean) / std)
        if draws is None:
            out, sweeps, remaining = solve_chained(self, z, missing, None, max_iter, tol)
            converged = bool(remaining <= tol)
            if throw and not converged:
                raise ConvergenceError("imputer", remaining, tol, f"{sweeps} Newton steps on the chained equations")
            result = np.where(missing, np.asarray(out) * std + mean, rows)
            if check:
                _check_filled(self, result, missing)
            return Imputation(result, None, converged, float(remaining))
        # All m runs of all queries in one vmapped call (row i of draw k is query i).
        tiled_z, tiled_missing = np.tile(z, (draws, 1)), np.tile(missing, (draws, 1))
        outs = solve_chained(self, tiled_z, tiled_missing, jax.random.PRNGKey(seed), max_iter, tol)[0].reshape(
            (draws,) + z.shape)
        vals = np.where(missing, np.asarray(outs) * std + mean, rows)
        est = vals.mean(0)
        if check:
            _check_filled(self, est, missing)
        spread = np.sqrt((1 + 1 / draws) * vals.var(0, ddof=1))
        return Imputation(est, spread, True, 0.0)  # draws run a fixed 20 burn-in sweeps: nothing to miss
