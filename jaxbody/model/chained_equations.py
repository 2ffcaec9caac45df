"""The chained equations themselves: one sweep, its fixed point by Newton's method, and MICE's draws.

What :class:`jaxbody.model.imputer.Imputer` runs, on its arrays (mean, std,
Gram matrix, the training-only systems' inverses), in standardized units and
float64. Deterministic: the conditional Gaussian mean, confirmed by one sweep,
else Newton's steps on sweep(z) = z with the training-only sweep's Jacobian.
Stochastic (a PRNG key): MICE's burn-in sweeps with the regressions' residual
noise drawn. Vmapped over queries and jit-compiled.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from jaxbody.persistent_jit import persistent_jit
from jaxbody.precision import float64

__all__ = ["solve_chained"]  # every function takes the Imputer (jaxbody.model.imputer) as its first argument

D = 19  # measurements
MIN_BATCH = 8  # the smallest padded batch of more than one query


def _sweep(imputer: eqx.Module, z, missing, key):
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


def _conditional_mean(imputer: eqx.Module, z, missing):
    """The Gaussian conditional mean of the missing entries given the known (standardized units).

    C = Z^T Z / n is the table's correlation matrix in standardized units.
    """
    known = (~missing).astype(z.dtype)
    corr = imputer.gram[:D, :D] / imputer.n
    system = corr * known[:, None] * known[None, :] + jnp.diag(1.0 - known)
    return jnp.where(missing, corr @ jnp.linalg.solve(system, z * known), z)


def _chained(imputer: eqx.Module, z: Float[Array, "19"], missing: Bool[Array, "19"], key, max_iter, tol):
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


def _training_sweep_jacobian(imputer: eqx.Module, missing):
    """(19, 19) the Jacobian of one sweep with the training-only regressions (the query's row left out, which
    moves it by O(1/n)): a sweep with fixed regressions is linear, entry j's update replacing row j of the
    running Jacobian by beta_j^T times it."""
    masks = 1.0 - jnp.eye(D + 1, dtype=imputer.gram.dtype)[:D]
    betas = jnp.einsum("jab,jb->ja", imputer.inverses, imputer.gram[:, :D].T * masks)  # (D, D + 1)
    jac = jnp.eye(D, dtype=imputer.gram.dtype)
    for j in range(D):  # unrolled: a loop here, vmapped over a large batch, hung XLA's CPU runtime
        jac = jnp.where(missing[j], jac.at[j].set(betas[j, :D] @ jac), jac)
    return jac


def solve_chained(imputer, z, missing, key, max_iter, tol) -> tuple[np.ndarray, int, float]:
    """Chained equations for (m, 19) standardized queries, in float64: (values, most steps, largest residual)."""
    n = len(z)
    if n == 0:
        return np.zeros((0, D)), 0, 0.0
    # Padded with copies of the last query to one query, or a power of two from MIN_BATCH: a new batch size
    # would compile for about 1.7 s (padding's answers are dropped; each query is solved on its own).
    size = 1 if n == 1 else max(MIN_BATCH, 1 << (n - 1).bit_length())
    z = np.concatenate([z, np.repeat(z[-1:], size - n, 0)])
    missing = np.concatenate([missing, np.repeat(missing[-1:], size - n, 0)])
    with float64():
        # max_iter and tol as arrays: traced, so other values do not recompile.
        out, sweeps, remaining = _impute_batch(imputer, jnp.asarray(z, jnp.float64), jnp.asarray(missing), key,
                                               jnp.int32(max_iter), jnp.float64(tol))
        return np.asarray(out)[:n], int(np.max(sweeps)), float(np.max(remaining))


@persistent_jit
def _impute_batch(imputer, z, missing, key, max_iter, tol):
    if key is None:
        return jax.vmap(lambda a, b: _chained(imputer, a, b, None, max_iter, tol))(z, missing)
    keys = jax.random.split(key, z.shape[0])
    return jax.vmap(lambda a, b, k: _chained(imputer, a, b, k, max_iter, tol))(z, missing, keys)
