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

import warnings
import weakref
from typing import Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from jaxbody.errors import ConvergenceError, PlausibilityWarning
from jaxbody.measurements.names import MEASUREMENT_NAMES
from jaxbody.measurements.real_people import real_statistics
from jaxbody.measurements.request import query_rows
from jaxbody.online.plausibility import check_imputed, check_request
from jaxbody.precision import float64

__all__ = ["Imputer", "as_table", "imputer_for"]

D = len(MEASUREMENT_NAMES)
MAX_DRAWS = 1000  # MICE needs tens of draws; more only costs memory
MAX_DRAWN_ROWS = 2_000_000  # draws x queries in one call: 300 MB of float64 rows, tripled while running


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


class Imputer(eqx.Module):
    """Chained-equation imputer fitted on a complete (n, 19) table (mm, kg).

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
        return Imputer(mean, std, gram, np.linalg.inv(systems), int(n))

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
               throw: bool = True, check: bool = True):
        """Fill the missing measurements.

        Args:
            known: a dict {name: value} for one person (returns a dict of all 19),
                or an (m, 19) array with NaN for the unknowns (returns (m, 19)).
            draws: None for the deterministic imputation; m >= 2 for m stochastic
                imputations pooled by Rubin's rules, returning (estimate, spread).
            max_iter: most Newton steps on the chained equations' fixed point.
            tol: stop when the last Newton step and a sweep's change at the
                answer are both below tol, in standardized units (1e-5 is about
                1e-3 mm).
            check: judge the request (:mod:`jaxbody.online.plausibility`): an impossible
                one, or an imputed value that is not positive, raises ValueError;
                a far-fetched one warns (:class:`jaxbody.errors.PlausibilityWarning`).
            throw: a deterministic run that does not reach tol in max_iter steps
                raises :class:`ConvergenceError` (its residual in standardized
                units); with False it returns what it reached.

        The chained equations run in float64 (the float64 policy of
        :mod:`jaxbody.precision`): the measurements are highly correlated.
        """
        rows, single = query_rows(known)
        if draws is not None and not (isinstance(draws, int) and 2 <= draws <= MAX_DRAWS):
            raise ValueError(f"draws must be a whole number from 2 to {MAX_DRAWS} (Rubin's rules need 2), got {draws}")
        if draws is not None and draws * len(rows) > MAX_DRAWN_ROWS:
            raise ValueError(f"{draws} draws of {len(rows)} queries exceed {MAX_DRAWN_ROWS} rows: split the queries")
        found = check_request(self, rows) if check else []
        if found:  # one warning a call, however many queries
            more = f" (and {len(found) - 1} more of the {len(rows)} queries)" if len(found) > 1 else ""
            warnings.warn(found[0] + more, PlausibilityWarning, stacklevel=3)
        missing = np.isnan(rows)
        z = np.where(missing, 0.0, (rows - np.asarray(self.mean)) / np.asarray(self.std))
        if draws is None:
            out, sweeps, remaining = _run(self, z, missing, None, max_iter, tol)
            if throw and not remaining <= tol:
                raise ConvergenceError("imputer", remaining, tol, f"{sweeps} Newton steps on the chained equations")
            result = np.where(missing, np.asarray(out) * np.asarray(self.std) + np.asarray(self.mean), rows)
            if check:
                check_imputed(result, ~missing)
            return _pack(result, single)
        # All m runs of all queries in one vmapped call (row i of draw k is query i).
        tiled_z, tiled_missing = np.tile(z, (draws, 1)), np.tile(missing, (draws, 1))
        outs = _run(self, tiled_z, tiled_missing, jax.random.PRNGKey(seed), max_iter, tol)[0].reshape(
            (draws,) + z.shape)
        vals = np.where(missing, np.asarray(outs) * np.asarray(self.std) + np.asarray(self.mean), rows)
        est = vals.mean(0)
        if check:
            check_imputed(est, ~missing)
        spread = np.sqrt((1 + 1 / draws) * vals.var(0, ddof=1))
        return _pack(est, single), _pack(spread, single)


def _pack(values, single):
    return {k: float(v) for k, v in zip(MEASUREMENT_NAMES, values[0])} if single else values


def _sweep(imputer: Imputer, z, missing, key):
    """One chained-equation sweep: each missing entry in turn replaced by its regression on the others."""
    eye = jnp.eye(D + 1, dtype=z.dtype)

    def update(j, state):
        z, key = state
        ze = jnp.append(z, 1.0)
        m = 1.0 - eye[j]
        # Regress j on the others over the training rows plus the query: the
        # query adds u u^T (u = its masked row) to the training-only system.
        u = ze * m
        inv = imputer.inverses[j]
        rhs = (imputer.gram[:, j] + ze * ze[j]) * m
        x0, w = inv @ rhs, inv @ u
        beta = x0 - w * (u @ x0) / (1.0 + u @ w)
        pred = ze @ beta
        if key is not None:
            key, sub = jax.random.split(key)
            # Residual variance of the regression: (z_j^T z_j - beta^T X^T z_j) / (n - D).
            gjj = imputer.gram[j, j] + ze[j] ** 2
            resid = jnp.maximum(gjj - beta @ rhs, 0.0) / (imputer.n + 1 - D)
            pred = pred + jnp.sqrt(resid) * jax.random.normal(sub)
        return jnp.where(missing[j], z.at[j].set(pred), z), key

    return jax.lax.fori_loop(0, D, update, (z, key))


def _conditional_mean(imputer: Imputer, z, missing):
    """The Gaussian conditional mean of the missing entries given the known (standardized units).

    C = Z^T Z / n is the table's correlation matrix in standardized units.
    """
    known = (~missing).astype(z.dtype)
    corr = imputer.gram[:D, :D] / imputer.n
    system = corr * known[:, None] * known[None, :] + jnp.diag(1.0 - known)
    return jnp.where(missing, corr @ jnp.linalg.solve(system, z * known), z)


def _chained(imputer: Imputer, z: Float[Array, "19"], missing: Bool[Array, "19"], key, max_iter, tol):
    """One query's chained-equation run, in standardized units. Returns (z, iterations, residual).

    Deterministic: the conditional mean, confirmed by a sweep, else Newton's
    steps on sweep(z) = z with the training-only sweep's Jacobian; the residual
    is the sweep's change at the answer.
    Stochastic (a key): MICE's 20 burn-in sweeps from the same start.
    """
    z = _conditional_mean(imputer, jnp.where(missing, 0.0, z), missing)
    if key is not None:
        z, _ = jax.lax.fori_loop(0, 20, lambda _, state: _sweep(imputer, state[0], missing, state[1]), (z, key))
        return z, jnp.int32(20), jnp.asarray(0.0, z.dtype)

    both = missing[:, None] & missing[None, :]
    eye = jnp.eye(D, dtype=z.dtype)
    jac = _training_sweep_jacobian(imputer, missing)
    # Only the missing entries move: the known rows and columns are decoupled (identity). The step's matrix
    # is fixed, so it is inverted once, outside the loop (a LAPACK solve inside a vmapped while_loop also
    # hung XLA's CPU runtime on batches of more than about a thousand queries).
    step_matrix = jnp.linalg.inv(jnp.where(both, jac - eye, -eye))

    def change(z):
        return _sweep(imputer, z, missing, None)[0] - z  # zero at the known entries

    def step(state):
        z, it, g = state
        z = z - step_matrix @ g
        return z, it + 1, change(z)

    def not_done(state):
        _, it, g = state
        return (jnp.max(jnp.abs(g)) > tol) & (it < max_iter)

    # The residual is the sweep's own change at the answer: the first sweep normally confirms the conditional
    # mean (one sweep a query) and no step is taken; the steps are the net.
    z, it, g = jax.lax.while_loop(not_done, step, (z, jnp.int32(0), change(z)))
    return z, it, jnp.where(jnp.any(missing), jnp.max(jnp.abs(g)), 0.0)


def _training_sweep_jacobian(imputer: Imputer, missing):
    """(19, 19) the Jacobian of one sweep with the training-only regressions (the query's row left out, which
    moves it by O(1/n)): a sweep with fixed regressions is linear, entry j's update replacing row j of the
    running Jacobian by beta_j^T times it."""
    masks = 1.0 - jnp.eye(D + 1, dtype=imputer.gram.dtype)[:D]
    betas = jnp.einsum("jab,jb->ja", imputer.inverses, imputer.gram[:, :D].T * masks)  # (D, D + 1)
    jac = jnp.eye(D, dtype=imputer.gram.dtype)
    for j in range(D):  # unrolled: a loop here, vmapped over a large batch, hung XLA's CPU runtime
        jac = jnp.where(missing[j], jac.at[j].set(betas[j, :D] @ jac), jac)
    return jac


def _run(imputer, z, missing, key, max_iter, tol) -> tuple[np.ndarray, int, float]:
    """Chained equations for (m, 19) standardized queries, in float64: (values, most steps, largest residual)."""
    if len(z) == 0:
        return np.zeros((0, D)), 0, 0.0
    with float64():
        imp = _on_device(imputer)
        # max_iter and tol as arrays: traced, so other values do not recompile.
        out, sweeps, remaining = _impute_batch(imp, jnp.asarray(z, jnp.float64), jnp.asarray(missing), key,
                                               jnp.int32(max_iter), jnp.float64(tol))
        return np.asarray(out), int(np.max(sweeps)), float(np.max(remaining))


_DEVICE: dict = {}


def _on_device(imputer):
    """The Imputer's arrays as float64 device arrays, made once per Imputer object (a query is ~0.3 ms, the
    copies alone would be as much again)."""
    hit = _DEVICE.get(id(imputer))
    if hit is None or hit[0]() is not imputer:
        if len(_DEVICE) > 16:
            _DEVICE.clear()
        hit = (weakref.ref(imputer), jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), imputer))
        _DEVICE[id(imputer)] = hit
    return hit[1]


@eqx.filter_jit
def _impute_batch(imputer, z, missing, key, max_iter, tol):
    if key is None:
        return jax.vmap(lambda a, b: _chained(imputer, a, b, None, max_iter, tol))(z, missing)
    keys = jax.random.split(key, z.shape[0])
    return jax.vmap(lambda a, b, k: _chained(imputer, a, b, k, max_iter, tol))(z, missing, keys)


def imputer_for(train_config: dict, sex: str, train_measurements) -> "Imputer":
    """The model's Imputer: from the shipped real people's statistics when the [train] config says
    ``imputer = "real"``, else fitted on the training bodies' measurements."""
    source = train_config.get("imputer", "population")
    if source == "real":
        st = real_statistics(sex)
        return Imputer.from_statistics(st.mean, st.std, st.corr, st.n)
    if source != "population":
        raise ValueError(f"[train] imputer must be 'real' or 'population', got {source!r}")
    return Imputer.fit(np.asarray(train_measurements))
