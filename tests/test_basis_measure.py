"""Measurements straight from the features (jaxbody.online.basis_measure) and the lazy batch Body."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbody.measurements import MEASUREMENT_NAMES, measure_batch
from jaxbody.model.maps import METHODS
from jaxbody.online.basis_measure import measure_features
from jaxbody.online.maps import features_of, reshape_vertices


@pytest.mark.slow
@pytest.mark.parametrize("method", METHODS)
def test_features_measure_like_the_mesh(mini_model, method):
    x = features_of(mini_model, jnp.asarray(np.asarray(mini_model.test_measurements)))
    x = jnp.concatenate([x, 2.5 * jax.random.normal(jax.random.PRNGKey(1), (8, 19))])  # far from the mean too
    got = np.asarray(measure_features(mini_model.measure_bases[method], x))
    want = measure_batch(mini_model.definition, np.asarray(reshape_vertices(mini_model, x, method)))
    np.testing.assert_allclose(got[:, 1:], want[:, 1:], atol=0.01)  # mm
    np.testing.assert_allclose(got[:, 0], want[:, 0], atol=0.005)  # kg


@pytest.mark.slow
def test_batch_body_builds_its_vertices_lazily_and_alike(mini_model):
    truth = np.asarray(mini_model.test_measurements)[:3]
    given = {k: truth[:, i] for i, k in enumerate(MEASUREMENT_NAMES) if k in ("height", "weight", "chest")}
    batch = mini_model.reshape(given, exact=False)  # the paper's mode measures from the features (exact builds)
    assert batch._vertices is None  # nothing built yet
    blocks = list(batch.iter_vertices(chunk=2))
    assert [s for s, _ in blocks] == [0, 2] and batch._vertices is None
    streamed = np.concatenate([v for _, v in blocks])
    np.testing.assert_allclose(streamed, batch.vertices, atol=1e-6)
    for i in range(3):
        one = mini_model.reshape({k: float(v[i]) for k, v in given.items()}, exact=False)
        np.testing.assert_allclose(batch.vertices[i], one.vertices, atol=1e-6)
        # float32 sums in another order (a batch's padding and chunks): equal to 0.01 mm, as the mesh below.
        assert batch.measured["chest"][i] == pytest.approx(one.measured["chest"], abs=0.01)
    # The measured values are the mesh's own.
    np.testing.assert_allclose(np.stack([batch.measured[k] for k in MEASUREMENT_NAMES], 1),
                               measure_batch(mini_model.definition, batch.vertices), atol=0.01)
