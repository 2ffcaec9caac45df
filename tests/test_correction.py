"""The training bodies' correction: a body meets its targets, stays smooth, and is rebuilt the same everywhere."""

from __future__ import annotations

import numpy as np
import pytest

from jaxbody.measurements import MEASUREMENT_NAMES
from jaxbody.training.correction import CORRECTION_TOLERANCE, apply_corrections, correction_fields, solve_corrections

UNITS = np.array([0.1] + [1.0] * 18)


@pytest.fixture(scope="module")
def setting():
    from jaxbody.data.synth import anny_faces, mean_body, synthesize
    from jaxbody.measurements import load_definition

    definition = load_definition("anny", sex="male")
    bodies = synthesize("male", 3, seed=7, progress=False).vertices
    return definition, bodies, correction_fields("male", definition), np.asarray(anny_faces()), mean_body("male")


def _offsets(n):
    """What Anny's men miss real men by, in kind: a longer rise, a shorter back, taller, heavier, a wider chest."""
    d = np.zeros((n, 19))
    for name, by in (("natural_waist_rise", 40.0), ("neck_to_gluteal_hip", -30.0), ("height", 25.0),
                     ("weight", 2.0), ("chest", 20.0), ("gluteal_hip", -25.0)):
        d[:, MEASUREMENT_NAMES.index(name)] = by
    return d


@pytest.mark.slow
def test_a_corrected_body_measures_its_targets_and_stays_smooth(setting):
    from jaxbody.data.creases import crease_scores
    from jaxbody.measurements import measure_batch

    definition, bodies, fields, faces, reference = setting
    before = np.asarray(measure_batch(definition, bodies), np.float64)
    targets = before + _offsets(len(bodies))
    amplitudes, residual = solve_corrections(definition, bodies, fields, targets)
    assert (residual <= CORRECTION_TOLERANCE).all(), residual
    moved = apply_corrections(bodies, fields, amplitudes)
    got = np.asarray(measure_batch(definition, moved), np.float64)
    assert (np.abs(got - targets) / UNITS <= CORRECTION_TOLERANCE).all()  # measured again, not the solver's word
    assert np.allclose(moved[..., 2].min(axis=1), 0.0, atol=1e-6)  # on the floor
    # Smooth: no more folded edges than the body had, and no vertex moved far (the fields are bands, not spikes).
    assert (crease_scores(moved, faces, reference) <= crease_scores(bodies, faces, reference) + 2.0).all()
    step = np.linalg.norm(moved - bodies, axis=2)
    assert step.max() < 0.08
    # Neighbouring vertices move alike: the displacement's change along an edge is a small share of the edge.
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    shift = moved - bodies
    strain = (np.linalg.norm(shift[:, e[:, 0]] - shift[:, e[:, 1]], axis=2)
              / np.linalg.norm(bodies[:, e[:, 0]] - bodies[:, e[:, 1]], axis=2))
    assert np.percentile(strain, 99.9) < 0.15


@pytest.mark.slow
def test_a_body_at_its_targets_is_left_alone(setting):
    from jaxbody.measurements import measure_batch

    definition, bodies, fields, *_ = setting
    targets = np.asarray(measure_batch(definition, bodies[:1]), np.float64)
    amplitudes, residual = solve_corrections(definition, bodies[:1], fields, targets)
    assert residual[0] <= 0.01 and np.abs(amplitudes).max() < 0.05
    np.testing.assert_allclose(apply_corrections(bodies[:1], fields, amplitudes), bodies[:1], atol=2e-5)


def test_bad_shapes_are_refused():
    fields = np.zeros((38, 5, 3), np.float32)
    with pytest.raises(ValueError, match="amplitudes"):
        apply_corrections(np.zeros((2, 5, 3)), fields, np.zeros((2, 19)))
    with pytest.raises(ValueError, match="vertices"):
        apply_corrections(np.zeros((5, 3)), fields, np.zeros((1, 38)))


@pytest.mark.slow
def test_the_shipped_corrections_rebuild_the_bodies_they_were_solved_on():
    """Without ../shared: the population a user rebuilds measures what the shipped file says it does."""
    from jaxbody.measurements import load_definition, measure_batch
    from jaxbody.measurements.real_people import real_corrections
    from jaxbody.training.pipeline import real_population

    for sex in ("female", "male"):
        amplitudes, corrected = real_corrections(sex)
        rows = np.argsort(-np.abs(amplitudes).max(axis=1))[:2]  # the most corrected bodies
        got = np.asarray(measure_batch(load_definition("anny", sex=sex), real_population(sex, rows=rows,
                                                                                         progress=False).vertices))
        np.testing.assert_allclose(got / UNITS, corrected[rows] / UNITS, atol=0.05)


@pytest.mark.slow
def test_the_corrected_population_measures_its_real_people(spring_dir):
    from jaxbody.measurements.real_people import real_corrections

    for sex in ("female", "male"):
        path = spring_dir / f"{sex}_measurements.csv"
        header = ["weight" if h == "weight_kg" else h for h in path.read_text().splitlines()[0].split(",")]
        table = np.loadtxt(path, delimiter=",", skiprows=1)[:, [header.index(k) for k in MEASUREMENT_NAMES]]
        _, corrected = real_corrections(sex)
        miss = np.abs(corrected - table) / UNITS
        assert np.mean(miss.max(axis=1) <= CORRECTION_TOLERANCE) >= 0.99, sex
        assert miss[:, 1:].mean() < 0.2  # length average in mm (Anny's closest bodies: 8.6 / 13.0)
