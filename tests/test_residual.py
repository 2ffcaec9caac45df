import numpy as np
import pytest

from jaxbody.training.residual import residual_modes


def population(n=60, v=50, d=4, seed=0):
    """Bodies = affine map of features + two known residual directions + a per-body translation.

    The directions are translation-free and orthonormal, and their coefficients exactly
    uncorrelated with stds 0.03 and 0.01, so the principal modes are known exactly.
    """
    rng = np.random.default_rng(seed)
    linear = rng.normal(size=(d, 3 * v)) * 0.01
    offset = rng.normal(size=3 * v)
    x = rng.normal(size=(n, d))
    raw = rng.normal(size=(2, v, 3))
    directions = np.linalg.qr((raw - raw.mean(1, keepdims=True)).reshape(2, -1).T)[0].T  # (2, 3V)
    c = rng.normal(size=(n, 2))
    c = np.linalg.qr(c - c.mean(0))[0] * np.sqrt(n - 1)  # centred, uncorrelated, unit sample std
    coef = c * [0.03, 0.01]
    shift = rng.normal(size=(n, 1, 3))
    bodies = (x @ linear + offset + coef @ directions).reshape(n, v, 3) + shift
    return bodies, x, linear, offset, coef, directions


def centred_residual(bodies, x, linear, offset):
    r = bodies.reshape(len(bodies), -1) - (x @ linear + offset)
    r = r.reshape(bodies.shape)
    r = (r - r.mean(1, keepdims=True)).reshape(len(bodies), -1)
    return r - r.mean(0)


def test_matches_sklearn_pca():
    from sklearn.decomposition import PCA

    bodies, x, linear, offset, *_ = population()
    bodies = bodies + np.random.default_rng(1).normal(size=bodies.shape) * 1e-3  # full rank
    modes = residual_modes(bodies.astype(np.float32), x, linear, offset, 5).reshape(5, -1)
    pca = PCA(5).fit(centred_residual(bodies.astype(np.float32).astype(np.float64), x, linear, offset))
    ref = pca.components_ * np.sqrt(pca.explained_variance_)[:, None]  # one std along each component
    signs = np.sign(np.sum(modes * ref, axis=1))
    np.testing.assert_allclose(modes * signs[:, None], ref, atol=2e-5)


def test_recovers_known_directions_and_ignores_translation():
    bodies, x, linear, offset, coef, directions = population()
    modes = residual_modes(bodies, x, linear, offset, 10).reshape(-1, directions.shape[1])
    # Two directions of variance exist: no more modes come back, however many are asked.
    assert modes.shape[0] == 2
    # Each mode is its direction (up to sign), one population std long: the per-body
    # shift must not leak into the modes.
    for m, d, c in zip(modes, directions, coef.T):
        assert abs(m @ d) / np.linalg.norm(m) > 1 - 1e-6
        np.testing.assert_allclose(np.linalg.norm(m), c.std(ddof=1), rtol=1e-5)


def test_at_most_n_minus_one_and_exact_bodies_give_none():
    bodies, x, linear, offset, *_ = population(n=5)
    noisy = bodies + np.random.default_rng(2).normal(size=bodies.shape)
    assert residual_modes(noisy, x, linear, offset, 64).shape[0] == 4
    exact = (x @ linear + offset).reshape(bodies.shape)
    assert residual_modes(exact, x, linear, offset, 8).shape[0] == 0
    assert residual_modes(noisy, x, linear, offset, 0).shape == (0, bodies.shape[1], 3)


def test_errors():
    bodies, x, linear, offset, *_ = population(n=6)
    with pytest.raises(ValueError, match="6 bodies but 5 feature rows"):
        residual_modes(bodies, x[:5], linear, offset, 3)
    with pytest.raises(ValueError, match="k must be >= 0"):
        residual_modes(bodies, x, linear, offset, -1)


def test_model_carries_its_modes(mini_model):
    """The trained model's modes span the training bodies' residual about their own RFE body."""
    import jax.numpy as jnp

    from jaxbody.measurements import measure_batch
    from jaxbody.online.maps import features_of
    from jaxbody.training.pipeline import split
    from tests.conftest import quick_dataset

    ds = quick_dataset("female")  # the mini model's training data (conftest)
    tr, _ = split(40, 0.1, 0)
    train_measurements = np.asarray(mini_model.train_measurements)
    np.testing.assert_allclose(train_measurements, measure_batch(mini_model.definition, ds.vertices[tr]), rtol=1e-5)
    modes = np.asarray(mini_model.residual_modes, np.float64)
    assert modes.shape == (len(tr) - 1, mini_model.n_vertices, 3)  # 36 bodies span 35 directions
    flat = modes.reshape(len(modes), -1)
    norms = np.linalg.norm(flat, axis=1)
    assert np.all(np.diff(norms) <= 1e-6)  # decreasing variance
    unit = flat / norms[:, None]
    np.testing.assert_allclose(unit @ unit.T, np.eye(len(modes)), atol=1e-4)
    # Every training body's (centred) residual lies in their span.
    mm = mini_model.methods["rfe"]
    x = np.asarray(features_of(mini_model, jnp.asarray(train_measurements)), np.float64)
    r = ds.vertices[tr].reshape(len(tr), -1) - (x @ np.asarray(mm.linear, np.float64) + np.asarray(mm.offset))
    r = r.reshape(len(tr), -1, 3)
    r = (r - r.mean(1, keepdims=True)).reshape(len(tr), -1)
    r -= r.mean(0)
    left = r - (r @ unit.T) @ unit
    assert np.linalg.norm(left) < 1e-3 * np.linalg.norm(r)
