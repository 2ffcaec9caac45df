import json

import numpy as np
import pytest

from jaxbody.errors import ConvergenceError
from jaxbody.measurements import MEASUREMENT_NAMES
from jaxbody.measurements.units import check_plausible as check_units
from jaxbody.measurements.units import parse_assignments
from jaxbody.model.imputer import Imputer


@pytest.fixture(scope="module")
def gaussian():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(19, 19))
    cov = a @ a.T / 19 + 0.1 * np.eye(19)
    mu = rng.normal(size=19) * 10 + 100
    x = rng.multivariate_normal(mu, cov, size=3000)
    return x, Imputer.fit(x), rng


def test_imputer_equals_conditional_mean(gaussian):
    x, imp, rng = gaussian
    mean, cov = x.mean(0), np.cov(x.T, bias=True)
    q = x[:6] + rng.normal(size=(6, 19))
    mask = rng.uniform(size=q.shape) < 0.6
    out = imp.impute(np.where(mask, np.nan, q), check=False).values
    for i in range(len(q)):
        m, k = mask[i], ~mask[i]
        cond = mean[m] + cov[np.ix_(m, k)] @ np.linalg.solve(cov[np.ix_(k, k)], q[i, k] - mean[k])
        np.testing.assert_allclose(out[i, m], cond, atol=1e-4 * np.abs(cond).max())
        np.testing.assert_array_equal(out[i, k], q[i, k])  # known values never altered


def test_imputer_none_and_all_known(gaussian):
    x, imp, _ = gaussian
    none = imp.impute(np.full((1, 19), np.nan), check=False).values
    np.testing.assert_allclose(none[0], x.mean(0), rtol=1e-5)
    full = imp.impute(x[:3], check=False).values
    np.testing.assert_array_equal(full, x[:3])


def test_imputer_dict_api_and_draws(gaussian):
    x, imp, _ = gaussian
    table = {k: x[:, i] for i, k in enumerate(MEASUREMENT_NAMES)}
    imp2 = Imputer.fit(table)
    a = imp2.impute({"height": float(x[0, 1]), "weight": float(x[0, 0])}, check=False).as_dict()
    assert set(a) == set(MEASUREMENT_NAMES) and a["height"] == float(x[0, 1])
    drawn = imp2.impute({"height": float(x[0, 1])}, draws=8, seed=3, check=False)
    est, spread = drawn.as_dict(), drawn.as_dict(spread=True)
    assert est["height"] == float(x[0, 1])
    with pytest.raises(ValueError, match="no spread"):
        imp2.impute({"height": float(x[0, 1])}, check=False).as_dict(spread=True)
    assert spread["height"] == 0.0 and all(spread[k] > 0 for k in MEASUREMENT_NAMES if k != "height")
    with pytest.raises(ValueError, match="unknown measurement"):
        imp2.impute({"hat": 3.0}, check=False)
    with pytest.raises(ValueError, match="draws"):
        imp2.impute({"height": 1.0}, draws=1, check=False)
    with pytest.raises(ValueError, match="inf"):
        imp2.impute(np.full((1, 19), np.inf), check=False)
    with pytest.raises(ValueError, match="19 keys"):
        Imputer.fit({"height": [1, 2]})
    with pytest.raises(ValueError, match="NaN"):
        Imputer.fit(np.where(np.eye(40, 19) > 0, np.nan, 1.0) + np.arange(19))


def test_units():
    v = parse_assignments(["height=170cm", "weight=143.3lb", "chest=36in", "neck=0.35m", "knee=380mm"])
    assert v["height"] == pytest.approx(1700) and v["chest"] == pytest.approx(914.4)
    assert v["weight"] == pytest.approx(65.0, abs=0.01) and v["neck"] == pytest.approx(350)
    for bad, msg in (("height=170", "no unit"), ("hat=3cm", "unknown measurement"), ("weight=60cm", "not a weight"),
                     ("height", "NAME=VALUE"), ("height=170kg", "not a length")):
        with pytest.raises(ValueError, match=msg):
            parse_assignments([bad])
    with pytest.raises(ValueError, match="twice"):
        parse_assignments(["height=1m", "height=2m"])
    with pytest.raises(ValueError, match=r"no unit: add one of kg, lb \(e.g. weight=65kg\)"):
        parse_assignments(["weight=60"])  # the example is a weight, not weight=170cm
    with pytest.raises(ValueError, match="'1.6.5' is not a number"):
        parse_assignments(["height=1.6.5cm"])


def test_plausibility_messages():
    mean, std = np.full(19, 1000.0), np.full(19, 50.0)
    mean[0], std[0] = 70.0, 15.0

    def check_plausible(values, mean, std):
        return check_units(values, mean - 5 * std, mean + 5 * std, what="mean +- 5 std")

    with pytest.raises(ValueError, match=r"height = 100 mm is outside .* \(is it in cm"):
        check_plausible({"height": 100.0}, mean, std)
    with pytest.raises(ValueError, match="lb"):
        check_plausible({"weight": 200.0}, mean, std)
    with pytest.raises(ValueError, match="not a number"):
        check_plausible({"chest": float("nan")}, mean, std)
    check_plausible({"chest": 1100.0}, mean, std)
    # A wide population range must not admit a weight of 0 or below (its mean - 5 std is negative here).
    wide = std.copy()
    wide[0] = 20.0
    for w in (-10.0, 0.0):
        with pytest.raises(ValueError, match="positive"):
            check_plausible({"weight": w}, mean, wide)


@pytest.mark.slow
def test_reshape_api(mini_model):
    truth = np.asarray(mini_model.test_measurements[0])
    given = {"height": float(truth[1]), "weight": float(truth[0]), "chest": float(truth[3])}
    body = mini_model.reshape(given)  # exact by default: it measures the given values
    assert body.vertices.shape == (13718, 3) and body.faces.shape == (27420, 3)
    assert body.used["height"] == given["height"]
    for k, v in given.items():
        assert abs(body.measured[k] - v) <= (0.05 if k == "weight" else 0.5), k
    batch = mini_model.reshape({k: np.array([v, v]) for k, v in given.items()})
    assert batch.vertices.shape == (2, 13718, 3)
    np.testing.assert_allclose(batch.vertices[0], body.vertices, atol=1e-4)
    plain = mini_model.reshape(given, exact=False)  # the paper's mode: the maps' body, off by millimetres
    ref = mini_model.reshape(given, solver="reference")  # the reference path is the paper's mode (never exact)
    assert np.abs(ref.vertices - plain.vertices).max() < 1e-5
    full = {k: float(v) for k, v in zip(MEASUREMENT_NAMES, truth)}
    assert mini_model.reshape(full, impute=False).used == pytest.approx(full)
    with pytest.raises(ValueError, match="impute=False"):
        mini_model.reshape(given, impute=False)
    with pytest.raises(ValueError, match="in cm"):
        mini_model.reshape({"height": 165.0})
    with pytest.raises(ValueError, match="method"):
        mini_model.reshape(given, method="pca")


@pytest.mark.slow
def test_cli_reshape_and_impute(mini_model_path, tmp_path, capsys):
    from jaxbody.cli import main

    out = tmp_path / "b.obj"
    assert main(["reshape", "--model", str(mini_model_path), "height=165cm", "weight=60kg", "-o", str(out),
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert out.exists() and res["given"]["height"] == 1650.0 and len(res["measured"]) == 19
    rejected = tmp_path / "r.obj"
    assert main(["reshape", "--model", str(mini_model_path), "height=165", "-o", str(rejected)]) == 2
    assert "no unit" in capsys.readouterr().err and not rejected.exists()
    assert main(["reshape", "--model", str(mini_model_path), "height=16.5m", "-o", str(rejected)]) == 2
    assert "plausible range" in capsys.readouterr().err and not rejected.exists()
    assert main(["impute", "--model", str(mini_model_path), "height=165cm", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert "weight" in res["imputed"] and "height" not in res["imputed"]


def test_imputer_batch_equals_single_and_raises(gaussian):
    x, imp, _ = gaussian
    q = np.where(np.arange(19) < 3, x[:4], np.nan)
    batch = imp.impute(q, check=False).values
    for i in range(4):
        one = imp.impute({k: float(x[i, j]) for j, k in enumerate(MEASUREMENT_NAMES[:3])}, check=False).as_dict()
        np.testing.assert_allclose([one[k] for k in MEASUREMENT_NAMES], batch[i], rtol=1e-9, atol=1e-6)
    with pytest.raises(ConvergenceError, match="imputer did not converge") as info:
        imp.impute(q, max_iter=1, tol=0.0, check=False)
    assert info.value.residual > 0.0
    loose = imp.impute(q, max_iter=1, tol=0.0, throw=False, check=False)  # what it reached, flagged, not raised
    assert not loose.converged and loose.residual > 0.0 and np.isfinite(loose.values).all()
    assert imp.impute(q, check=False).converged
    with pytest.raises(ValueError, match="for one person"):
        loose.as_dict()
    assert imp.impute(np.zeros((0, 19)), check=False).values.shape == (0, 19)


@pytest.mark.slow
def test_demo(mini_model_path, tmp_path, monkeypatch, capsys):
    from PIL import Image

    from jaxbody.cli import main

    monkeypatch.setenv("JAXBODY_CACHE", str(mini_model_path.parent))  # holds model-female and model-male
    assert main(["demo", "--out-dir", str(tmp_path / "demo")]) == 0
    assert "training" not in capsys.readouterr().out  # the cached models were used
    objs = sorted((tmp_path / "demo").glob("*.obj"))
    assert len(objs) == 5
    sheet = np.asarray(Image.open(tmp_path / "demo" / "contact_sheet.png"))
    assert (sheet[:400] < 250).mean() > 0.03  # bodies drawn, not a blank sheet
    # Each body front and side at one scale (1.8 m and 0.8 m wide views), a label under each, and nothing cut at
    # the views' edges (a tall man's hands fit).
    view = 400 / 2.1  # pixels per metre
    assert sheet.shape[1] == 5 * (round(1.8 * view) + round(0.8 * view))
    assert sheet.shape[0] > 400 and (sheet[400:] < 128).any()
    ends = np.cumsum([round(1.8 * view), round(0.8 * view)] * 5)  # each view's right end
    for first, last in zip(np.concatenate([[0], ends[:-1]]), ends - 1):
        assert (sheet[:400, first] > 250).all() and (sheet[:400, last] > 250).all()


@pytest.mark.slow
def test_demo_retrains_an_outdated_cache(mini_model_path, tmp_path, monkeypatch, capsys):
    """A cached model of an older format version is retrained, not a crash."""
    import json
    import shutil

    import jaxbody.training.pipeline
    from jaxbody.cli import main

    cache = tmp_path / "cache"
    cache.mkdir()
    with np.load(mini_model_path) as z:
        header = json.loads(str(z["header"]))
        arrays = {k: z[k] for k in z.files if k != "header"}
    header["format_version"] = 1
    for sex in ("female", "male"):
        np.savez(cache / f"model-{sex}.npz", header=np.array(json.dumps(header)), **arrays)
    calls = []

    def train_from_config(config, *args, **kwargs):  # stands in for the 2-minute training
        calls.append(config)
        for sex in ("female", "male"):
            shutil.copy(mini_model_path.parent / f"model-{sex}.npz", cache / f"model-{sex}.npz")

    monkeypatch.setattr(jaxbody.training.pipeline, "train_from_config", train_from_config)
    monkeypatch.setenv("JAXBODY_CACHE", str(cache))
    assert main(["demo", "--out-dir", str(tmp_path / "demo")]) == 0
    out = capsys.readouterr().out
    assert len(calls) == 1 and "format version 1" in out and "training it again" in out
    assert len(list((tmp_path / "demo").glob("*.obj"))) == 5


def test_imputer_fast_path_is_the_chained_sweeps_fixed_point():
    """Newton with the training-only sweep's Jacobian lands where plain chained sweeps end up (0.01 mm)."""
    import jax
    import jax.numpy as jnp

    from jaxbody.model import chained_equations as imputer_module
    from jaxbody.precision import float64

    rng = np.random.default_rng(5)
    a = rng.normal(size=(19, 19))
    cov = a @ a.T / 19 + 0.05 * np.eye(19)  # collinear, so plain sweeps contract slowly
    x = rng.multivariate_normal(rng.uniform(300, 1500, 19), cov * 400, size=60)  # few rows: the query matters
    imp = Imputer.fit(x)
    q = x[:4] + rng.normal(size=(4, 19)) * 20
    mask = np.zeros((4, 19), bool)
    mask[:, 5:] = True
    fast = imp.impute(np.where(mask, np.nan, q), check=False).values
    with float64():
        dev = imp  # its arrays are float64 device arrays already
        z = jnp.asarray(np.where(mask, 0.0, (q - np.asarray(imp.mean)) / np.asarray(imp.std)))
        missing = jnp.asarray(mask)
        start = jax.vmap(lambda a, b: imputer_module._conditional_mean(dev, a, b))(z, missing)
        sweeps = jax.jit(jax.vmap(lambda a, b: jax.lax.fori_loop(
            0, 20000, lambda _, s: imputer_module._sweep(dev, s, b, None)[0], a)))
        plain = np.asarray(sweeps(start, missing)) * np.asarray(imp.std) + np.asarray(imp.mean)
    np.testing.assert_allclose(fast[mask], plain[mask], atol=0.01)
    # And the fixed point is the conditional mean itself: a query on every regression's plane leaves the fits as
    # they are (the fast path's premise), even with the query's row in the regressions and only 60 rows.
    cond = np.asarray(start) * np.asarray(imp.std) + np.asarray(imp.mean)
    np.testing.assert_allclose(cond[mask], plain[mask], atol=1e-6)
