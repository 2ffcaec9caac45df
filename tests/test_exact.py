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
    # The arm 30 cm longer, the hand-to-shoulder not (the body space, trained on bodies that measure real people,
    # reaches 15 cm and most single far values).
    far[MEASUREMENT_NAMES.index("neck_shoulder_elbow_wrist")] += 300
    # The body space alone cannot reach it, and says what it reached.
    with pytest.raises(ConvergenceError, match=r"could not be met in the body space: [a-z_]+ asked [0-9.]+, reached"):
        exact_vertices(mini_model, far, local=False)
    out = exact_vertices(mini_model, far, throw=False, local=False)
    assert float(out.residual) > TOLERANCE and not bool(out.reached) and not np.asarray(out.local).any()
    with pytest.raises(ValueError, match="bool mask"):
        exact_vertices(mini_model, far, meet=np.ones(19))
    with pytest.raises(ValueError, match="collapsed"):
        mini_model.reshape({"height": 1650.0}, exact=True, solver="reference")
    # The CLI: exact is the default; --no-exact is the paper's mode.
    assert main(["reshape", "--model", str(mini_model_path), "height=165cm", "weight=60kg", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert abs(res["measured"]["height"] - 1650) <= 0.5 and abs(res["measured"]["weight"] - 60) <= 0.05
    assert main(["reshape", "--model", str(mini_model_path), "height=165cm", "weight=60kg", "--no-exact",
                 "--json"]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert plain["measured"]["height"] != res["measured"]["height"]
    # A request no body has (the crotch above the waist) is refused naming the two values, one line, exit 2.
    values = [f"{k}={v:.1f}{'kg' if k == 'weight' else 'mm'}" for k, v in zip(MEASUREMENT_NAMES, far)]
    crotch = round(float(far[MEASUREMENT_NAMES.index("outer_natural_waist_to_floor")]) + 20.0, 1)
    values[MEASUREMENT_NAMES.index("crotch_knee_floor")] = f"crotch_knee_floor={crotch}mm"
    assert main(["reshape", "--model", str(mini_model_path), *values]) == 2
    err = capsys.readouterr().err
    assert f"crotch_knee_floor = {crotch:g} mm is not less than outer_natural_waist_to_floor" in err
    assert "Traceback" not in err and err.count("\n") == 1


def _real_rows(spring_dir, sex, n, seed=0):
    t = np.genfromtxt(spring_dir / f"{sex}_measurements.csv", delimiter=",", skip_header=1)
    return t[np.random.default_rng(seed).choice(len(t), n, replace=False)]


@pytest.mark.slow
@pytest.mark.parametrize("sex", ["female", "male"])
def test_exact_meets_every_real_person(spring_dir, mini_model_path, sex):
    """Real people of the release's tables, all 19 given and 5 given: with the default model (the compact one the
    package ships) every one is met to 0.5 mm / 0.05 kg; where the body space reached alone (trained on bodies
    that measure real people, it now reaches most), no local field was added. The 40-body mini model, whose body
    space is far poorer, still meets nine in ten."""
    from jaxbody.model.file import load_model, shipped_model_path

    rows = _real_rows(spring_dir, sex, 40, seed=3).astype(np.float32)
    mini = exact_vertices(load_model(mini_model_path.with_name(f"model-{sex}.npz")), rows, throw=False)
    assert (np.asarray(mini.residual) <= TOLERANCE).mean() >= 0.9
    if not shipped_model_path(sex).exists():
        pytest.skip("the compact default models are not built in this tree (tools/derive_compact_models.py)")
    model = load_model(shipped_model_path(sex))
    alone = exact_vertices(model, rows, local=False, throw=False)
    out = exact_vertices(model, rows)  # raises if any is not met
    assert (np.abs(np.asarray(out.measured) - rows) / UNITS).max() <= TOLERANCE  # measured again: every one met
    met = np.asarray(alone.residual) <= TOLERANCE
    assert not np.asarray(out.local)[met].any()  # where the body space reached, no field was added
    five = ["height", "weight", "chest", "natural_waist", "maximum_hip"]
    idx = [MEASUREMENT_NAMES.index(k) for k in five]
    body = model.reshape({k: rows[:, i] for k, i in zip(five, idx)})  # exact by default, the rest imputed
    got = np.stack([body.measured[k] for k in five], 1)
    assert (np.abs(got - rows[:, idx]) / UNITS[idx]).max() <= TOLERANCE


def test_local_fields_move_their_own_measurement_and_stay_local(mini_model):
    """Each field moves its own measurement by one unit at the template, and (but for height and weight) fades
    away from its path: under 12 % of its largest move 15 cm from it, under 1 % at 30 cm (REACH is 3 cm)."""
    import jax

    from jaxbody.measurements.measure import measure, path_points

    m = mini_model
    fields = np.asarray(m.local_fields, np.float64)
    template = np.asarray(m.template, np.float64)
    jac = np.asarray(jax.jacrev(lambda v: measure(m.definition, v))(jax.numpy.asarray(template, "float32")))
    effect = np.einsum("ivd,jvd->ij", jac, fields)  # measurement i moved by field j
    np.testing.assert_allclose(np.diag(effect), UNITS, rtol=1e-3)
    points = np.asarray(path_points(m.definition, template))
    owner = np.asarray(m.definition.point_measurement)
    for i, name in enumerate(MEASUREMENT_NAMES):
        if name in ("height", "weight"):
            continue
        path = points[owner == i]
        distance = np.min(np.linalg.norm(template[:, None] - path[None], axis=-1), axis=1)
        move = np.linalg.norm(fields[i], axis=1)
        assert move[distance > 0.15].max() <= 0.12 * move.max(), name
        assert move[distance > 0.30].max() <= 0.01 * move.max(), name
