"""The refusal distance of requests: how tools/derive_refuse_distance.py chooses and checks it, the file
jaxbody.measurements.plausibility reads it from, and every way that file can be wrong."""

import importlib.util
import json
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from jaxbody.measurements import plausibility

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tool():
    path = ROOT / "tools" / "derive_refuse_distance.py"
    spec = importlib.util.spec_from_file_location("derive_refuse_distance", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def refuse_file(monkeypatch, tmp_path):
    """Point plausibility at a file of the test's making (the cache cleared before and after)."""
    path = tmp_path / "refuse_distance.json"
    monkeypatch.setattr(plausibility, "REFUSE_FILE", path)
    plausibility._refuse_distance.cache_clear()
    yield path
    plausibility._refuse_distance.cache_clear()


def _table(n, seed):
    rng = np.random.default_rng(seed)
    mix = rng.normal(size=(19, 19)) / 19 + np.eye(19)
    return 1000.0 + 50.0 * rng.normal(size=(n, 19)) @ mix


def test_batched_distances_agree_with_scipy_mahalanobis(tool):
    from scipy.spatial.distance import mahalanobis

    fit, rows = _table(300, 0), _table(20, 1)
    imputer = tool.imputer_of(fit)
    z_cov = np.cov(((fit - fit.mean(0)) / fit.std(0)).T, bias=True)
    got = tool.distances(imputer, rows)
    want = [mahalanobis((r - fit.mean(0)) / fit.std(0), np.zeros(19), np.linalg.inv(z_cov)) for r in rows]
    np.testing.assert_allclose(got, want, rtol=1e-9)
    np.testing.assert_allclose(got, [plausibility.distance(imputer, r)[0] for r in rows], rtol=1e-9)


def test_the_choice_is_the_farthest_out_of_sample_person_rounded_up(tool):
    tables = {"female": _table(400, 2), "male": _table(300, 3)}
    chosen = tool.choose(tables, seed=7, splits=4)
    far = max(s["far"].max() for s in chosen["per_sex"].values())
    assert chosen["value"] == np.ceil(far) and chosen["value"] - far < 1.0
    for sex, s in chosen["per_sex"].items():  # the two halves partition the table
        assert len(s["set"]) + len(s["check"]) == len(tables[sex]) and s["far"].shape == (8,)
        both = np.concatenate([s["set"], s["check"]])
        assert np.unique(both, axis=0).shape == tables[sex].shape
    # Out of sample lies farther than in sample: the reason the choice is made on unseen people.
    s = chosen["per_sex"]["female"]
    assert s["far"].max() > tool.distances(tool.imputer_of(s["set"]), s["set"]).max()
    assert tool.choose(tables, seed=7, splits=4)["value"] == chosen["value"]  # seeded


def test_the_shipped_value_is_what_the_tool_chooses_and_every_checked_person_passes(tool, spring_dir):
    """The file holds the tool's choice on the release's tables (seed and splits as recorded in it), and the check
    half, judged by the set half's Imputer, has no person at or beyond it."""
    shipped = json.loads(resources.files("jaxbody.measurements").joinpath("refuse_distance.json").read_text())
    tables = {sex: tool.read_table(spring_dir / f"{sex}_measurements.csv") for sex in tool.SEXES}
    chosen = tool.choose(tables, shipped["chosen_on_seed"], shipped["splits"])
    assert chosen["value"] == shipped["refuse_distance"] == plausibility.REFUSE_DISTANCE
    for s in chosen["per_sex"].values():
        assert tool.distances(tool.imputer_of(s["set"]), s["check"]).max() < chosen["value"]


def test_the_tool_writes_the_file_and_its_report(tool, spring_dir, tmp_path):
    out, doc = tmp_path / "r.json", tmp_path / "r.md"
    shipped = plausibility.REFUSE_FILE
    tool.main(["--splits", "3", "--out", str(out), "--doc", str(doc), "--spring-dir", str(spring_dir)])
    value = plausibility.read_refuse_distance(out)
    text = doc.read_text()
    assert f"REFUSE_DISTANCE = {value:g} std" in text and "Every person of the check half accepted" in text
    assert plausibility.REFUSE_FILE == shipped  # the tool put the shipped path back


def test_a_missing_spring_dir_is_named(tool, tmp_path):
    with pytest.raises(SystemExit, match="not a directory"):
        tool.main(["--spring-dir", str(tmp_path / "nowhere"), "--out", str(tmp_path / "r.json")])
    assert not (tmp_path / "r.json").exists()


def test_the_request_check_reads_the_file_on_first_use(refuse_file):
    refuse_file.write_text(json.dumps({"refuse_distance": 4.0}))
    assert plausibility.REFUSE_DISTANCE == 4.0
    imputer = type("Imputer", (), {})()  # two independent values, the 17 others unit std about zero
    imputer.mean, imputer.std, imputer.n = np.zeros(19), np.ones(19), 10
    imputer.gram = 10.0 * np.eye(19)
    row = np.full(19, np.nan)
    row[[2, 3]] = 3.0, 3.0  # 4.24 std: refused at 4, accepted (with a warning) at 5
    with pytest.raises(ValueError, match="no person has this combination"):
        plausibility.check_request(imputer, row)
    refuse_file.write_text(json.dumps({"refuse_distance": 5.0}))
    plausibility._refuse_distance.cache_clear()
    assert plausibility.check_request(imputer, row)  # a warning, not a refusal


@pytest.mark.parametrize("content, match", [
    (None, "is missing"),
    ("{not json", "not what tools/derive_refuse_distance.py writes"),
    ('{"other": 3}', "not what tools/derive_refuse_distance.py writes"),
    ('{"refuse_distance": "far"}', "not what tools/derive_refuse_distance.py writes"),
    ('[33]', "not what tools/derive_refuse_distance.py writes"),
    ('{"refuse_distance": -1}', "not a positive distance"),
    ('{"refuse_distance": true}', "not what tools/derive_refuse_distance.py writes"),
    ('{"refuse_distance": Infinity}', "not a positive distance"),
    ('{"refuse_distance": NaN}', "not a positive distance"),
])
def test_a_bad_file_is_refused_with_the_remedy(refuse_file, content, match):
    if content is not None:
        refuse_file.write_text(content)
    with pytest.raises(ValueError, match=match) as e:
        plausibility.REFUSE_DISTANCE
    assert "regenerate.py --only refuse_distance" in str(e.value) and str(refuse_file) in str(e.value)


def test_an_unreadable_file_is_refused_as_such(refuse_file):
    refuse_file.mkdir()  # a directory where the file should be: reading it fails for root as well
    with pytest.raises(ValueError, match="could not be read"):
        plausibility.read_refuse_distance(refuse_file)
