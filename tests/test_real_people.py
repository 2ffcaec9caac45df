"""Real people: the shipped statistics, the Imputer built from them, acceptance, the calibrated population."""

from __future__ import annotations

import numpy as np
import pytest

from jaxbody.measurements import MEASUREMENT_NAMES
from jaxbody.measurements.real_people import (
    MARGIN_FLOOR,
    MARGIN_STD,
    real_corrections,
    real_parameters,
    real_statistics,
    statistics_of,
)
from jaxbody.measurements.units import check_plausible
from jaxbody.model.imputer import Imputer
from jaxbody.training.pipeline import imputer_for


def _table(n=300, seed=0):
    rng = np.random.default_rng(seed)
    base = rng.standard_normal((n, 4))
    mix = rng.standard_normal((4, 19))
    return 500.0 + 40.0 * (base @ mix) + 5.0 * rng.standard_normal((n, 19))


def _real(spring_dir, sex):
    path = spring_dir / f"{sex}_measurements.csv"
    header = ["weight" if h == "weight_kg" else h for h in path.read_text().splitlines()[0].split(",")]
    t = np.loadtxt(path, delimiter=",", skiprows=1)
    return t[:, [header.index(k) for k in MEASUREMENT_NAMES]]


def test_statistics_of_a_known_table():
    t = _table()
    st = statistics_of(t)
    np.testing.assert_allclose(st.mean, t.mean(0))
    np.testing.assert_allclose(st.std, t.std(0))
    np.testing.assert_allclose(st.corr, np.corrcoef(t, rowvar=False))
    np.testing.assert_allclose(st.low, np.maximum(t.min(0) - MARGIN_STD * t.std(0), MARGIN_FLOOR * t.min(0)))
    np.testing.assert_allclose(st.high, t.max(0) + MARGIN_STD * t.std(0))
    with pytest.raises(ValueError, match="table"):
        statistics_of(t[:, :5])


def test_imputer_from_statistics_is_the_imputer_of_the_table():
    t = _table()
    rng = np.random.default_rng(1)
    q = np.where(rng.random((50, 19)) < 0.6, np.nan, _table(50, seed=2))
    q[:, 0] = _table(50, seed=2)[:, 0]  # at least one given
    st = statistics_of(t)
    a = Imputer.fit(t).impute(q, check=False).values  # a made-up table, not people
    b = Imputer.from_statistics(st.mean, st.std, st.corr, st.n).impute(q, check=False).values
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-6)
    with pytest.raises(ValueError, match="expected mean"):
        Imputer.from_statistics(st.mean[:5], st.std, st.corr, st.n)
    with pytest.raises(ValueError, match="imputer must be"):
        imputer_for({"imputer": "tailor"}, "female", t)


def test_shipped_statistics():
    for sex, n in (("female", 1531), ("male", 1217)):
        st = real_statistics(sex)
        assert st.n == n
        assert st.mean.shape == (19,) and st.corr.shape == (19, 19)
        assert (st.low < st.mean).all() and (st.mean < st.high).all() and (st.low >= 0).all()
        np.testing.assert_allclose(np.diag(st.corr), 1.0)
    # Women are shorter and lighter than men on average, as in any adult population.
    f, m = real_statistics("female"), real_statistics("male")
    assert f.mean[1] < m.mean[1] - 100 and f.mean[0] < m.mean[0]
    with pytest.raises(ValueError, match="sex"):
        real_statistics("child")


def test_implausible_values_are_still_refused_with_the_unit_hint():
    st = real_statistics("female")
    with pytest.raises(ValueError, match=r"height = 170 mm is outside .* \(is it in cm"):
        check_plausible({"height": 170.0}, st.low, st.high)
    with pytest.raises(ValueError, match="is it in cm"):
        check_plausible({"chest": 99.0}, st.low, st.high)
    with pytest.raises(ValueError, match="positive"):
        check_plausible({"weight": 0.0}, st.low, st.high)


def test_the_plausible_range_set_on_half_the_people_accepts_the_other_half(spring_dir):
    """The plausible range (extremes widened by MARGIN_STD std) built from one half of each table accepts every
    person of the other half, all 19 given and random subsets imputed inside it; a value just past it is refused."""
    rng = np.random.default_rng(0)
    for sex in ("female", "male"):
        t = _real(spring_dir, sex)
        order = rng.permutation(len(t))
        fit, held = t[order[: len(t) // 2]], t[order[len(t) // 2:]]
        st = statistics_of(fit)
        check_plausible({k: held[:, i] for i, k in enumerate(MEASUREMENT_NAMES)}, st.low, st.high)
        # How much room the held-out half leaves, in fit std: the margin is not all used up.
        room = np.minimum((held.min(0) - st.low) / st.std, (st.high - held.max(0)) / st.std)
        assert room.min() > 0.5, (sex, room.min())
        q = np.where(rng.random(held.shape) < rng.uniform(0.1, 0.9, (len(held), 1)), held, np.nan)
        q[:, 1] = held[:, 1]  # height, always, so that every row has something
        filled = Imputer.from_statistics(st.mean, st.std, st.corr, st.n).impute(q).values
        assert np.isfinite(filled).all() and ((filled >= st.low) & (filled <= st.high)).all()
        with pytest.raises(ValueError, match="outside the plausible range"):
            check_plausible({"chest": float(st.high[MEASUREMENT_NAMES.index("chest")]) * 1.01}, st.low, st.high)


def test_snapshot_the_calibrated_population_stays_near_the_real_statistics():
    """The population the maps learn from (Anny's closest bodies, corrected) carries the real statistics, and a
    regression snapshot of Anny's closest bodies alone (docs/real_people.md has the figures; with the three
    ring-making local changes held at 0 they miss the documented targets, which the correction closes)."""
    from jaxbody.data.synth import WEIGHT_LIMIT

    for sex in ("female", "male"):
        st = real_statistics(sex)
        pheno, local, fitted = real_parameters(sex)
        corrected = real_corrections(sex)[1]
        assert len(pheno) == len(local) == len(fitted) == len(corrected) == st.n
        weight = pheno[:, 3]
        others = np.delete(pheno, 3, axis=1)
        assert (others >= 0).all() and (others <= 1).all() and (np.abs(local) <= 1).all()
        assert (weight >= 0).all() and (weight <= WEIGHT_LIMIT).all()
        # The corrected population: the targets (mean within 0.25 std, std ratio 0.85-1.15, correlations
        # within 0.05), met with room.
        z = (corrected.mean(0) - st.mean) / st.std
        ratio = corrected.std(0) / st.std
        corr = np.abs(np.corrcoef(corrected, rowvar=False) - st.corr)[np.triu_indices(19, 1)].mean()
        assert np.abs(z).max() < 0.01 and np.abs(ratio - 1).max() < 0.01 and corr < 0.005
        # Anny's closest bodies, the snapshot: mean |z| 0.22 women, 0.34 men; std ratio from 0.55 / 0.52;
        # correlations 0.045 / 0.075.
        z = (fitted.mean(0) - st.mean) / st.std
        ratio = fitted.std(0) / st.std
        corr = np.abs(np.corrcoef(fitted, rowvar=False) - st.corr)[np.triu_indices(19, 1)].mean()
        assert np.abs(z).mean() < 0.4 and ratio.min() > 0.45 and ratio.max() < 1.15 and corr < 0.09
    # Anny's weight slider alone tops out near 71 kg at average height: the heaviest women need more (14 % of
    # them with the definitions carried per sex; over 20 % with the earlier, female-only one).
    pheno = real_parameters("female")[0]
    assert (pheno[:, 3] > 1).mean() > 0.1


@pytest.mark.slow
def test_the_heaviest_calibrated_bodies_are_heavy_and_smooth():
    from jaxbody.data.creases import CREASE_LIMIT, crease_scores
    from jaxbody.data.synth import anny_faces, mean_body
    from jaxbody.measurements import load_definition, measure_batch
    from jaxbody.training.pipeline import real_population

    pheno, _, fitted = real_parameters("female")
    rows = np.argsort(-pheno[:, 3])[:3]  # the furthest extrapolated weight sliders
    for corrected in (False, True):  # Anny's closest bodies, and the same corrected toward their people
        ds = real_population("female", rows=rows, progress=False, corrected=corrected)
        assert (crease_scores(ds.vertices, anny_faces(), mean_body("female")) <= CREASE_LIMIT).all()
        got = np.asarray(measure_batch(load_definition("anny"), ds.vertices))
        np.testing.assert_allclose(got, (real_corrections("female")[1] if corrected else fitted)[rows], atol=0.5)


@pytest.mark.slow
def test_the_weight_slider_extrapolates_linearly_and_is_bounded():
    from jaxbody.data.synth import FEMALE, LOCAL_CHANGES, WEIGHT_LIMIT, age_slider, synthesize_parameters

    pheno = np.array([[FEMALE, float(age_slider(40.0)), 0.5, w, 0.5, 0.5] for w in (0.5, 1.0, 1.5)])
    local = np.zeros((3, len(LOCAL_CHANGES)))
    v = synthesize_parameters("female", pheno, local, progress=False).vertices.astype(np.float64)
    # Past its heaviest target Anny continues the last segment's blend: 1.0 -> 1.5 repeats 0.5 -> 1.0
    # (up to each body's own floor placement, a translation).
    d_out, d_in = v[2] - v[1], v[1] - v[0]
    np.testing.assert_allclose(d_out - d_out.mean(0), d_in - d_in.mean(0), atol=2e-5)
    assert np.abs(d_in).max() > 0.01
    with pytest.raises(ValueError, match="weight slider"):
        synthesize_parameters("female", np.array([[FEMALE, 0.7, 0.5, WEIGHT_LIMIT + 0.1, 0.5, 0.5]]),
                              local[:1], progress=False)
    with pytest.raises(ValueError, match="weight slider"):
        synthesize_parameters("female", np.array([[FEMALE, 0.7, 1.2, 0.5, 0.5, 0.5]]), local[:1], progress=False)


@pytest.mark.slow
def test_the_ring_making_local_changes_are_left_out_of_the_fit():
    from jaxbody.data.calibration import FIXED_CHANGES
    from jaxbody.data.synth import LOCAL_CHANGES

    for sex in ("female", "male"):
        local = real_parameters(sex)[1]
        assert not local[:, [LOCAL_CHANGES.index(n) for n in FIXED_CHANGES]].any(), sex
        assert np.abs(local).max() > 0.5  # the others are used


@pytest.mark.slow
def test_calibrated_bodies_measure_what_was_shipped():
    from jaxbody.measurements import load_definition, measure_batch
    from jaxbody.training.pipeline import real_population

    ds = real_population("male", rows=[0, 5, 17], progress=False, corrected=False)
    assert list(ds.ids) == ["real-male-00000", "real-male-00005", "real-male-00017"]
    got = np.asarray(measure_batch(load_definition("anny", sex="male"), ds.vertices))  # men by the men's
    np.testing.assert_allclose(got, real_parameters("male")[2][[0, 5, 17]], atol=0.5)


@pytest.mark.slow
def test_calibration_moves_bodies_toward_their_people():
    from jaxbody.data.calibration import calibrate
    from jaxbody.data.creases import CREASE_LIMIT
    from jaxbody.measurements import load_definition, measure_batch

    definition = load_definition("anny")
    pheno, _, shipped = real_parameters("female")
    # Four ordinary women and the four whose bodies went furthest past the weight slider's end.
    rows = np.concatenate([np.arange(4), np.argsort(-pheno[:, 3])[:4]])
    targets = shipped[rows].astype(np.float64)
    pop = calibrate("female", targets, lambda v: np.asarray(measure_batch(definition, v), np.float64), design=60,
                    rounds=3)
    assert pop.history[-1] < 0.7 * pop.history[0]
    assert pop.fitted.shape == (8, 19) and (np.abs(pop.local) <= 1).all()
    # The heaviest four are refitted past the slider's end (Anny extrapolated; three of four with the definitions
    # carried per sex, one at 0.97), heavier than the ordinary four.
    assert (pop.phenotype[4:, 3] > 1).sum() >= 3 and pop.phenotype[4:, 3].mean() > pop.phenotype[:4, 3].mean()
    assert (pop.crease <= CREASE_LIMIT).all()
    with pytest.raises(ValueError, match="targets"):
        calibrate("female", targets[:, :3], lambda v: v)


def test_default_config_is_the_calibrated_population():
    from jaxbody.training.pipeline import load_config

    for name in ("default", "quick"):
        cfg = load_config(name)
        assert cfg["data"]["source"] == "anny_real" and cfg["train"]["imputer"] == "real"


@pytest.mark.slow
def test_a_model_of_real_people_accepts_them_and_refuses_units(mini_model):
    st = real_statistics(mini_model.sex)
    low, high, what = mini_model.plausible_range
    np.testing.assert_allclose(low, st.low)
    np.testing.assert_allclose(high, st.high)
    assert "real people" in what
    np.testing.assert_allclose(mini_model.imputer.mean, st.mean)  # the Imputer is the real people's
    tall = {"height": float(st.high[1]) - 1.0, "weight": float(st.mean[0])}
    assert mini_model.reshape(tall).measured["height"] > 0
    with pytest.raises(ValueError, match="is it in cm"):
        mini_model.reshape({"height": 170.0})
