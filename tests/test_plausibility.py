"""The joint plausibility check (jaxbody.measurements.plausibility) and Imputer.distance."""

import numpy as np
import pytest
from scipy.spatial.distance import mahalanobis

from jaxbody.measurements import MEASUREMENT_NAMES
from jaxbody.measurements.plausibility import REFUSE_DISTANCE, check_request, chi_square_tail, distance
from jaxbody.model.imputer import Imputer


@pytest.fixture(scope="module")
def imputer():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(19, 19))
    cov = a @ a.T / 19 + 0.2 * np.eye(19)
    mean = np.r_[65.0, 1650.0, rng.uniform(300, 1200, 17)]
    std = np.r_[10.0, 60.0, rng.uniform(15, 60, 17)]
    corr = cov / np.sqrt(np.outer(np.diag(cov), np.diag(cov)))
    return Imputer.from_statistics(mean, std, corr, 2000), mean, std, corr


def row(**given):
    r = np.full(19, np.nan)
    for k, v in given.items():
        r[MEASUREMENT_NAMES.index(k)] = v
    return r


def test_distance_agrees_with_scipy(imputer):
    imp, mean, std, corr = imputer
    v = mean + std * np.linspace(-1, 1, 19)
    v[[4, 7, 11]] = np.nan
    known = ~np.isnan(v)
    d, k = distance(imp, v)
    cov = corr * np.outer(std, std)
    want = mahalanobis(v[known], mean[known], np.linalg.inv(cov[np.ix_(known, known)]))
    assert k == 16 and d == pytest.approx(want, rel=1e-9)
    assert distance(imp, np.full(19, np.nan)) == (0.0, 0)
    with pytest.raises(ValueError, match="shape"):
        distance(imp, np.zeros(5))


def test_chi_square_tail_agrees_with_scipy():
    from scipy.stats import chi2

    x = np.concatenate([[0.0, 1e-12, 0.5], np.geomspace(1e-3, 1400.0, 300)])
    for k in range(1, 20):  # every count of given values
        want = chi2.sf(x, k)
        got = chi_square_tail(x, k)
        assert got.shape == x.shape and got[0] == 1.0
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-300)
    assert chi_square_tail(np.array([[4.0]]), 3).shape == (1, 1)
    for bad in (0, -2, 2.5):
        with pytest.raises(ValueError, match="positive integer"):
            chi_square_tail(np.ones(2), bad)


def test_a_request_command_imports_no_scipy():
    """The joint check runs in every request; scipy's import would cost each command 0.2 s."""
    import subprocess
    import sys

    code = ("import sys, numpy as np; from jaxbody.measurements import plausibility as p; "
            "p.chi_square_tail(np.ones(3), 5); print(any(m == 'scipy' or m.startswith('scipy.') for m in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() \
        == "False"


def test_typical_requests_pass_and_far_ones_warn_or_refuse(imputer):
    imp, mean, std, corr = imputer
    assert check_request(imp, row(height=1650, weight=65)) == []
    assert check_request(imp, np.stack([row(height=1650, weight=65), row(height=1700, weight=70)])) == []
    i = 5
    far = mean[i] + 8 * std[i]  # 8 std out on one value: rare, but some person might be: a warning
    warnings = check_request(imp, row(height=1650, weight=65, **{MEASUREMENT_NAMES[i]: far}))
    assert len(warnings) == 1 and MEASUREMENT_NAMES[i] in warnings[0] and "far outside" in warnings[0]
    absurd = mean[i] + 1.2 * REFUSE_DISTANCE * std[i]
    with pytest.raises(ValueError, match=f"{MEASUREMENT_NAMES[i]} = .* is furthest off"):
        check_request(imp, row(height=1650, weight=65, **{MEASUREMENT_NAMES[i]: absurd}))


def test_body_mass_index_limits(imputer):
    imp = imputer[0]
    with pytest.raises(ValueError, match="body mass index of 10.0"):
        check_request(imp, row(height=1650, weight=27.2))  # 60 lb typed as kg
    with pytest.raises(ValueError, match="body mass index"):
        check_request(imp, row(height=1000, weight=150))


def test_the_refusal_distance_set_on_half_the_people_accepts_the_other_half(spring_dir):
    """REFUSE_DISTANCE against people it was not set on: an Imputer built from one half of each table must accept
    every person of the other half, with all 19 given and with random subsets; and a person pushed past the
    distance is refused (so the check does something)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
    from derive_real_people import read_table

    from jaxbody.measurements.plausibility import REFUSE_DISTANCE, distance
    from jaxbody.measurements.real_people import statistics_of

    rng = np.random.default_rng(3)
    for sex in ("female", "male"):
        table = read_table(spring_dir / f"{sex}_measurements.csv")
        order = rng.permutation(len(table))
        fit, held = table[order[: len(table) // 2]], table[order[len(table) // 2:]]
        st = statistics_of(fit)
        imp = Imputer.from_statistics(st.mean, st.std, st.corr, st.n)
        far = max(distance(imp, row)[0] for row in held)
        assert far < REFUSE_DISTANCE, (sex, far)  # the held-out half's farthest person (about 20 std)
        check_request(imp, held)  # all 19 given: none refused
        for _ in range(5):
            cols = rng.choice(19, rng.integers(2, 8), replace=False)
            sub = np.full_like(held, np.nan)
            sub[:, cols] = held[:, cols]
            check_request(imp, sub)
        # The farthest held-out person (weight and the geometry rules' values left out: those rules would answer
        # first), moved further out along its own direction until just past the distance, is refused by it.
        from jaxbody.measurements.plausibility import BELOW

        worst = held[int(np.argmax([distance(imp, row)[0] for row in held]))].copy()
        worst[[MEASUREMENT_NAMES.index(k) for k in {"weight"} | {n for a, b, _ in BELOW for n in (a, b)}]] = np.nan
        pushed = st.mean + (worst - st.mean) * (1.05 * REFUSE_DISTANCE / distance(imp, worst)[0])
        with pytest.raises(ValueError, match="no person has this combination"):
            check_request(imp, pushed[None])


def test_geometry_rules_refuse_what_no_body_has_and_hold_for_real_people(spring_dir):
    """BELOW: each pair is refused the other way round, naming both values; every real person keeps them with a
    margin (these are geometry, not statistics: set on nothing, checked on everyone)."""
    from jaxbody.measurements.names import MEASUREMENT_NAMES
    from jaxbody.measurements.plausibility import BELOW, check_geometry

    for sex in ("female", "male"):
        t = np.genfromtxt(spring_dir / f"{sex}_measurements.csv", delimiter=",", skip_header=1)
        check_geometry(t)
        for a, b, _ in BELOW:
            ratio = t[:, MEASUREMENT_NAMES.index(a)] / t[:, MEASUREMENT_NAMES.index(b)]
            assert ratio.max() < 0.95, (sex, a, b)
    for a, b, _ in BELOW:
        row = np.full((3, 19), np.nan)
        row[1, MEASUREMENT_NAMES.index(a)], row[1, MEASUREMENT_NAMES.index(b)] = 900.0, 850.0
        with pytest.raises(ValueError, match=rf"request 1: {a} = 900 mm is not less than {b} = 850 mm"):
            check_geometry(row)
        check_geometry(row[:1])  # nothing given: nothing to refuse
