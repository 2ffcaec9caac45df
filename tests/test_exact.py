"""Exact mode (jaxbody.online.exact)."""

import json

import numpy as np
import pytest

from jaxbody.errors import ConvergenceError
from jaxbody.measurements import MEASUREMENT_NAMES, measure_batch
from jaxbody.online.exact import TOLERANCE, UNITS, exact_vertices


@pytest.mark.slow
def test_exact_bodies_measure_what_was_asked(mini_model):
    model = mini_model
    pop = np.asarray(model.train_measurements)
    std = pop.std(0)
    # Bodies of the population (their 19 are consistent), and the mean pushed to +-3 std on one value
    # with the others imputed (soft).
    requests = np.asarray(model.test_measurements)[:4]
    out = exact_vertices(model, requests)
    miss = np.abs(measure_batch(model.definition, np.asarray(out.vertices)) - requests) / UNITS
    assert miss.max() <= TOLERANCE
    np.testing.assert_allclose(np.asarray(out.measured), measure_batch(model.definition, np.asarray(out.vertices)),
                               atol=0.02)
    assert np.asarray(out.vertices)[:, :, 2].min(axis=1) == pytest.approx(0.0, abs=1e-6)  # on the floor
    for name, sign in (("chest", 3), ("gluteal_hip", -3), ("height", 3), ("weight", -3)):
        i = MEASUREMENT_NAMES.index(name)
        given = {"height": pop[:, 1].mean(), "weight": pop[:, 0].mean()}
        given[name] = pop[:, i].mean() + sign * std[i] * (0.3 if name == "weight" else 1.0)
        body = model.reshape(given, exact=True)
        for k, v in given.items():
            limit = 0.05 if k == "weight" else 0.5
            assert abs(body.measured[k] - v) <= limit, (name, k, body.measured[k], v)
        # Imputed values are the body's own: measured equals used everywhere.
        assert all(abs(body.measured[k] - body.used[k]) <= (0.05 if k == "weight" else 0.5) for k in body.used)
    # Batch and single agree.
    batch = model.reshape({"height": np.array([1650.0, 1700.0]), "weight": np.array([60.0, 70.0])}, exact=True)
    one = model.reshape({"height": 1700.0, "weight": 70.0}, exact=True)
    np.testing.assert_allclose(batch.vertices[1], one.vertices, atol=1e-4)


@pytest.mark.slow
def test_exact_is_no_worse_than_plain_on_held_out_bodies(mini_model):
    from jaxbody.evaluation.experiments import test_split
    from tests.conftest import quick_dataset

    test = test_split(mini_model, quick_dataset("female"))
    truth = measure_batch(mini_model.definition, test.vertices)
    plain = mini_model.reshape({k: truth[:, i] for i, k in enumerate(MEASUREMENT_NAMES)}, impute=False)
    exact = mini_model.reshape({k: truth[:, i] for i, k in enumerate(MEASUREMENT_NAMES)}, impute=False, exact=True)
    err = lambda v: np.linalg.norm(v - test.vertices, axis=-1).mean()  # noqa: E731
    assert err(exact.vertices) <= err(plain.vertices) * 1.02
    got = np.stack([exact.measured[k] for k in MEASUREMENT_NAMES], 1)
    assert (np.abs(got - truth) / UNITS).max() <= TOLERANCE


@pytest.mark.slow
def test_unreachable_request_raises_with_what_was_reached(mini_model, mini_model_path, capsys):
    from jaxbody.cli import main

    far = np.asarray(mini_model.test_measurements)[0].copy()
    far[MEASUREMENT_NAMES.index("neck_shoulder_elbow_wrist")] += 150  # the arm longer, the hand-to-shoulder not
    with pytest.raises(ConvergenceError, match="neck_shoulder_elbow_wrist asked"):
        exact_vertices(mini_model, far)
    out = exact_vertices(mini_model, far, throw=False)
    assert float(out.residual) > TOLERANCE and not bool(out.reached)
    with pytest.raises(ValueError, match="bool mask"):
        exact_vertices(mini_model, far, meet=np.ones(19))
    with pytest.raises(ValueError, match="collapsed"):
        mini_model.reshape({"height": 1650.0}, exact=True, solver="reference")
    # The CLI: --exact builds the exact body, and an unreachable request is one line on stderr.
    assert main(["reshape", "--model", str(mini_model_path), "height=165cm", "weight=60kg", "--exact", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert abs(res["measured"]["height"] - 1650) <= 0.5 and abs(res["measured"]["weight"] - 60) <= 0.05
    values = [f"{k}={v:.1f}{'kg' if k == 'weight' else 'mm'}" for k, v in zip(MEASUREMENT_NAMES, far)]
    assert main(["reshape", "--model", str(mini_model_path), *values, "--exact"]) != 0
    err = capsys.readouterr().err
    assert "exact reshape" in err and "neck_shoulder_elbow_wrist asked" in err and "Traceback" not in err

