"""The ring score (jaxbody.data.rings): the vertical profile's curvature, and bands of it against a reference."""

import numpy as np
import pytest

from jaxbody.data.rings import K_NEAREST, meridian_curvature, ring_reference, ring_scores

ROWS, AROUND, DZ = 60, 48, 0.01  # a tube 0.6 m tall, rows 1 cm apart


def tube(radius_of_z):
    """A tube whose radius follows ``radius_of_z`` (metres), faces wound outward: (V, 3), (F, 3)."""
    z = np.arange(ROWS) * DZ
    theta = np.arange(AROUND) * 2 * np.pi / AROUND
    r = np.asarray(radius_of_z(z), np.float64)[:, None] * np.ones(AROUND)
    v = np.stack([r * np.cos(theta), r * np.sin(theta), np.broadcast_to(z[:, None], r.shape)], -1).reshape(-1, 3)
    idx = np.arange(ROWS * AROUND).reshape(ROWS, AROUND)
    a, b = idx[:-1], np.roll(idx[:-1], -1, axis=1)
    c, d = idx[1:], np.roll(idx[1:], -1, axis=1)
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([b, d, c], -1).reshape(-1, 3)])
    return v, faces


def sphere_zone(radius):
    return lambda z: np.sqrt(radius ** 2 - (z - 0.3) ** 2)


def bulge(amplitude, centre=0.3, width=0.08):
    return lambda z: 0.15 + amplitude * np.exp(-0.5 * ((z - centre) / width) ** 2)


def step(depth, at=0.3):
    return lambda z: 0.15 - depth * (z >= at)  # the profile steps in by ``depth`` between two rows


def _reference(seed=0, n=2 * K_NEAREST):
    """Tubes with smooth bulges of random amplitude; their 'measurements' the amplitude and radius repeated."""
    rng = np.random.default_rng(seed)
    amps = rng.uniform(-0.02, 0.03, n)
    bodies = np.stack([tube(bulge(a))[0] for a in amps])
    _, faces = tube(bulge(0.0))
    meas = np.repeat(amps[:, None], 19, 1) * 1000.0
    scored = np.ones(ROWS * AROUND, bool)
    scored[:AROUND * 2] = scored[-AROUND * 2:] = False  # the rims have no neighbour above or below
    return ring_reference(bodies, meas, faces, tube(bulge(0.0))[0], scored), faces


def test_meridian_curvature_is_the_profiles_curvature():
    v, faces = tube(sphere_zone(0.4))
    ref, _ = _reference()
    got = meridian_curvature(v, ref)
    middle = np.abs(v[ref.scored, 2] - 0.3) < 0.1
    # a sphere's profile bends outward (convex): 1/R; a straight tube's not at all
    np.testing.assert_allclose(got[middle], 1 / 0.4, rtol=0.01)
    straight, _ = tube(lambda z: np.full_like(z, 0.15))
    np.testing.assert_allclose(meridian_curvature(straight, ref), 0.0, atol=1e-6)
    # a batch is each body on its own
    np.testing.assert_allclose(meridian_curvature(np.stack([v, straight]), ref)[0], got)


def test_a_tilted_cylinders_profile_curvature_follows_eulers_formula():
    """The twist term: a cylinder tilted by alpha about x has, along the vertical's projection t, the normal
    curvature (1/r) (t . e_around)^2 (Euler), zero on the sides facing the tilt, largest on the others."""
    ref, _ = _reference()
    radius, alpha = 0.15, np.radians(25)
    v, _ = tube(lambda z: np.full_like(z, radius))
    tilt = np.array([[1, 0, 0], [0, np.cos(alpha), -np.sin(alpha)], [0, np.sin(alpha), np.cos(alpha)]])
    tilted = v @ tilt.T
    got = meridian_curvature(tilted, ref)
    theta = np.arctan2(v[ref.scored, 1], v[ref.scored, 0])
    # on the tilted tube, the around direction (-sin, cos, 0) rotated; t the vertical's unit tangent projection
    around = np.stack([-np.sin(theta), np.cos(theta), np.zeros_like(theta)], 1) @ tilt.T
    normal = np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], 1) @ tilt.T
    t = np.array([0.0, 0.0, 1.0]) - normal[:, 2:] * normal
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    expected = (t * around).sum(1) ** 2 / radius
    assert np.ptp(expected) > 1.0  # the twist matters here
    np.testing.assert_allclose(got, expected, atol=0.05 * expected.max())


def test_a_step_ring_scores_far_above_a_smooth_bulge_of_the_references_kind():
    ref, _ = _reference()
    meas = lambda a: np.full(19, a * 1000.0)  # noqa: E731
    smooth = ring_scores(tube(bulge(0.01))[0], meas(0.01), ref)
    ringed = ring_scores(tube(step(0.004))[0], meas(0.0), ref)
    assert smooth < 3.0
    assert ringed > 5 * max(smooth, 1.0)
    # the same depth at one vertex only is averaged away along the row: far below the ring
    dent, _ = tube(bulge(0.0))
    dent[30 * AROUND] *= (0.15 - 0.004) / 0.15
    assert ring_scores(dent, meas(0.0), ref) < ringed / 2
    # measurements pick the reference bodies: a body is judged against the tubes of its own bulge, and the same
    # body given another bulge's measurements is judged against tubes unlike it
    big = ring_scores(tube(bulge(0.03))[0], meas(0.03), ref)
    assert big < 3.0
    assert ring_scores(tube(bulge(0.03))[0], meas(-0.02), ref) > 2 * big
    # a batch of any shape is each body on its own
    pair = np.stack([tube(bulge(0.01))[0], tube(step(0.004))[0]])
    np.testing.assert_allclose(ring_scores(pair[None], np.stack([meas(0.01), meas(0.0)])[None], ref),
                               [[smooth, ringed]])


def test_bad_input_is_refused():
    ref, faces = _reference()
    v = tube(bulge(0.0))[0]
    with pytest.raises(ValueError, match="N >= 60"):
        ring_reference(v[None].repeat(10, 0), np.zeros((10, 19)), faces, v, np.ones(len(v), bool))
    with pytest.raises(ValueError, match="measurements must be"):
        ring_reference(v[None].repeat(60, 0), np.zeros((60, 18)), faces, v, np.ones(len(v), bool))
    with pytest.raises(ValueError, match="no scored vertex has a tangent vertical"):
        ring_reference(v[None].repeat(60, 0), np.zeros((60, 19)), faces, v, np.zeros(len(v), bool))
    bad = v.copy()
    bad[5] = np.nan
    with pytest.raises(ValueError, match="finite"):
        ring_scores(bad, np.zeros(19), ref)
    with pytest.raises(ValueError, match=r"shape \(2, 19\)"):
        ring_scores(np.stack([v, v]), np.zeros(38), ref)
    with pytest.raises(ValueError, match="measurements must be finite"):
        ring_scores(v, np.full(19, np.nan), ref)
    with pytest.raises(ValueError, match="finite"):
        ring_reference(v[None].repeat(60, 0), np.full((60, 19), np.nan), faces, v, np.ones(len(v), bool))


@pytest.mark.slow
def test_the_calibrations_local_changes_and_correction_raise_the_ring_score_of_real_men():
    """The rings of ../shared/pictures/calibrated_men.png (the same draw of five calibrated men) are what the
    score sees: Anny's closest bodies to them score higher than the same bodies with no local change, and the
    corrected bodies (what the model trains on) well above Anny's own men."""
    pytest.importorskip("anny")
    from jaxbody.data.synth import anny_faces, anny_model, mean_body, synthesize, synthesize_parameters
    from jaxbody.measurements import load_definition, measure_batch
    from jaxbody.measurements.real_people import real_parameters
    from jaxbody.training.body_parts import PART_NAMES, anny_vertex_parts
    from jaxbody.training.pipeline import real_population

    m = anny_model()
    part = anny_vertex_parts(list(m.bone_labels), m.vertex_bone_indices.numpy(), m.vertex_bone_weights.numpy())
    kind = np.array([PART_NAMES[p] if p < 4 else PART_NAMES[4 + (p - 4) // 2] for p in range(16)])[part]
    definition = load_definition("anny", sex="male")
    reference = synthesize("male", 300, seed=91, progress=False).vertices
    ring = ring_reference(reference, measure_batch(definition, reference), anny_faces(), mean_body("male"),
                          np.isin(kind, ["chest", "abdomen", "hip"]))
    score = lambda v: ring_scores(v, measure_batch(definition, v), ring)  # noqa: E731
    own = score(synthesize("male", 40, seed=78, progress=False).vertices)
    pheno, local, _ = real_parameters("male")
    rows = np.sort(np.random.default_rng(11).choice(len(pheno), 5, replace=False))  # real_population's draw
    closest = score(real_population("male", n=5, seed=11, progress=False, corrected=False).vertices)
    plain = score(synthesize_parameters("male", pheno[rows], np.zeros_like(local[rows]), progress=False).vertices)
    corrected = score(real_population("male", n=5, seed=11, progress=False).vertices)
    assert (closest > plain).sum() >= 4
    assert np.median(corrected) > 1.5 * np.median(own)
    assert np.median(plain) < np.percentile(own, 75)  # the same bodies without local changes read as Anny's own
