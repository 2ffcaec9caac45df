import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbody.data.mesh_graph import closed_surface
from jaxbody.errors import FileFormatError
from jaxbody.measurements import MEASUREMENT_NAMES, MeasurementDefinition, load_definition, measure, measure_batch
from jaxbody.measurements.control_points import parse_control_points, read_control_points
from jaxbody.measurements.definition import read_definition, save_definition
from jaxbody.measurements.measure import enclosed_volume

from .conftest import cylinder


def ring_definition(v, n_ring, z_ring, f):
    """A definition whose 'chest' is the ring at index z_ring of a cylinder, others 'open' empty."""
    idx = np.arange(z_ring * n_ring, (z_ring + 1) * n_ring)
    kinds = ["volume", "vertical_extent"] + ["open"] * 17
    kinds[MEASUREMENT_NAMES.index("chest")] = "closed"
    basis = np.zeros((19, 2, 3), np.float32)
    basis[MEASUREMENT_NAMES.index("chest")] = [[1, 0, 0], [0, 1, 0]]
    return MeasurementDefinition(
        point_vertices=jnp.asarray(np.stack([idx, idx, idx], 1), dtype=jnp.int32),
        point_weights=jnp.asarray(np.tile([1.0, 0, 0], (n_ring, 1)), dtype=jnp.float32),
        point_next=jnp.asarray(np.roll(np.arange(n_ring), -1), dtype=jnp.int32),
        point_measurement=jnp.full(n_ring, MEASUREMENT_NAMES.index("chest"), dtype=jnp.int32),
        plane_basis=jnp.asarray(basis),
        volume_faces=jnp.asarray(closed_surface(f, len(v))),
        n_vertices=len(v),
        kinds=tuple(kinds),
        density=1000.0,
    )


def test_cylinder_circumference_volume_height():
    n, r, h = 256, 0.1, 1.0
    v, f = cylinder(r, h, n=n)
    d = ring_definition(v, n, 3, f)
    out = np.asarray(measure(d, v))
    chest = out[MEASUREMENT_NAMES.index("chest")]
    polygon = 2 * n * r * np.sin(np.pi / n) * 1000
    assert chest == pytest.approx(polygon, rel=1e-5)
    assert out[1] == pytest.approx(1000.0, rel=1e-6)
    vol = 0.5 * n * r**2 * np.sin(2 * np.pi / n) * h  # a prism on the n-gon
    assert out[0] == pytest.approx(vol * 1000.0, rel=1e-4)
    tape = np.asarray(measure(d, v, tape=True))[MEASUREMENT_NAMES.index("chest")]
    assert tape == pytest.approx(polygon, rel=1e-4)


def test_tape_is_convex_hull_perimeter():
    from scipy.spatial import ConvexHull

    rng = np.random.default_rng(0)
    n = 200
    theta = np.sort(rng.uniform(0, 2 * np.pi, n))
    rad = 0.1 * (1 + 0.3 * np.sin(5 * theta))  # a star-shaped, non-convex loop
    v = np.column_stack([rad * np.cos(theta), rad * np.sin(theta), np.zeros(n)])
    f = np.array([[0, 1, 2]])
    d = ring_definition(v, n, 0, f)
    tape = float(measure(d, v, tape=True)[MEASUREMENT_NAMES.index("chest")])
    section = float(measure(d, v)[MEASUREMENT_NAMES.index("chest")])
    hull = ConvexHull(v[:, :2]).area * 1000
    assert tape == pytest.approx(hull, rel=2e-4)
    assert tape < section


def test_closed_box_volume_with_hole_capped():
    import trimesh

    box = trimesh.creation.box(extents=(0.2, 0.3, 0.5))
    v, f = np.asarray(box.vertices), np.asarray(box.faces)
    assert float(enclosed_volume(jnp.asarray(f), jnp.asarray(v))) == pytest.approx(0.03, rel=1e-5)
    # Remove the two triangles of one side (a planar hole): capping must restore the volume.
    side = np.nonzero(np.isclose(box.face_normals[:, 2], 1.0))[0]
    holed = np.delete(f, side, axis=0)
    capped = closed_surface(holed, len(v))
    assert len(capped) == len(f)
    assert float(enclosed_volume(jnp.asarray(capped), jnp.asarray(v))) == pytest.approx(0.03, rel=1e-5)


def test_closed_surface_rejects_non_triangles():
    with pytest.raises(ValueError, match="triangles"):
        closed_surface(np.zeros((4, 4), int), 10)


def test_spring_control_points_match_numpy(spring_dir, spring_mean):
    v, f = spring_mean
    d = read_control_points(spring_dir / "body_control_points.txt", f, v)
    got = np.asarray(measure(d, v))
    raw = parse_control_points(spring_dir / "body_control_points.txt")
    from jaxbody.measurements.control_points import RELEASE_NAMES

    for name, rows in raw.items():
        pts = np.array([sum(w * v[i] for i, w in zip(idx, ws)) for idx, ws in rows])
        expect = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum() * 1000
        key = RELEASE_NAMES.get(name, name)
        assert got[MEASUREMENT_NAMES.index(key)] == pytest.approx(expect, abs=0.1), key
    # Figures stated by the release's README.
    assert got[1] == pytest.approx(1631.6, abs=0.1)
    assert got[2] == pytest.approx(345.0, abs=0.1)
    assert got[3] == pytest.approx(979.2, abs=0.1)


def test_translation_invariance(spring_dir, spring_mean):
    v, f = spring_mean
    d = read_control_points(spring_dir / "body_control_points.txt", f, v)
    a = np.asarray(measure(d, v))
    b = np.asarray(measure(d, v + np.array([3.0, -2.0, 1.5])))
    np.testing.assert_allclose(a, b, rtol=2e-5, atol=0.05)


def test_measure_is_vmappable_and_differentiable(spring_dir, spring_mean):
    v, f = spring_mean
    d = read_control_points(spring_dir / "body_control_points.txt", f, v)
    batch = jnp.stack([jnp.asarray(v), 1.1 * jnp.asarray(v)])
    out = np.asarray(jax.vmap(lambda x: measure(d, x))(batch))
    np.testing.assert_allclose(out[1, 1:], 1.1 * out[0, 1:], rtol=1e-4)
    np.testing.assert_allclose(out[1, 0], 1.1**3 * out[0, 0], rtol=1e-4)
    g = jax.grad(lambda x: measure(d, x)[MEASUREMENT_NAMES.index("chest")])(jnp.asarray(v, jnp.float32))
    assert np.isfinite(np.asarray(g)).all() and np.abs(np.asarray(g)).sum() > 0


def test_wrong_vertex_count_and_shape(spring_dir, spring_mean):
    v, f = spring_mean
    d = read_control_points(spring_dir / "body_control_points.txt", f, v)
    with pytest.raises(ValueError, match="12500"):
        measure(d, v[:100])
    with pytest.raises(ValueError, match=r"\(V, 3\)"):
        measure(d, v[:, :2])
    with pytest.raises(ValueError, match="another topology"):
        read_control_points(spring_dir / "body_control_points.txt", f[:10], v[:1000])


def test_malformed_control_point_file(tmp_path):
    p = tmp_path / "cp.txt"
    p.write_text("#height\n2\n1 5 1\n")
    with pytest.raises(ValueError, match="ends after 1"):
        parse_control_points(p)
    p.write_text("#height\n1\n4 5 1\n")
    with pytest.raises(ValueError, match="malformed"):
        parse_control_points(p)
    p.write_text("height\n1\n1 5 1\n")
    with pytest.raises(ValueError, match="#name"):
        parse_control_points(p)


def test_anny_definition_shipped():
    d = load_definition("anny")
    assert d.n_vertices == 13718 and d.topology == "anny"
    assert d.kinds[0] == "volume" and d.kinds[1] == "vertical_extent"
    closed = {MEASUREMENT_NAMES[i] for i, k in enumerate(d.kinds) if k == "closed"}
    assert closed == {"neck", "chest", "belly_button_waist", "gluteal_hip", "natural_waist", "maximum_hip",
                      "upper_arm", "wrist", "knee", "maximum_thigh"}
    assert (np.bincount(np.asarray(d.point_measurement), minlength=19)[2:] > 10).all()


@pytest.mark.parametrize("sex", ["female", "male"])
def test_anny_definitions_ship_one_a_sex_named_in_the_file(sex, tmp_path):
    d = load_definition("anny", sex=sex)
    assert d.name == f"anny-{sex}" and d.n_vertices == 13718 and d.topology == "anny"
    assert read_definition(save_definition(d, tmp_path / "d.npz")).name == d.name  # the name survives a round trip
    other = load_definition("anny", sex="male" if sex == "female" else "female")
    # The same paths (same measurements, same kinds) placed from the other sex's mean: not the same points.
    assert d.kinds == other.kinds and not np.array_equal(np.asarray(d.point_weights)[:50],
                                                         np.asarray(other.point_weights)[:50])
    with pytest.raises(ValueError, match="sex must be 'female' or 'male', got 'boy'"):
        load_definition("anny", sex="boy")


def test_load_definition_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="anny"):
        load_definition(tmp_path / "nope.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(FileFormatError, match="truncated or corrupt"):
        load_definition(bad)
    d = load_definition("anny")
    good = tmp_path / "d.npz"
    save_definition(d, good)
    assert read_definition(good).n_vertices == d.n_vertices
    import json

    with np.load(good) as z:
        header = json.loads(str(z["header"]))
        arrays = {k: z[k] for k in z.files if k != "header"}
    header["density"] = 1.0  # an edited header fails the checksum that covers it
    np.savez(good, header=np.array(json.dumps(header)), **arrays)
    with pytest.raises(FileFormatError, match="checksum"):
        load_definition(good)


def test_load_control_point_file(spring_dir, spring_mean):
    """A control-point file loads through load_definition, given its mesh, as read_control_points reads it."""
    vertices, faces = spring_mean
    path = spring_dir / "body_control_points.txt"
    with pytest.raises(ValueError, match="needs the mesh"):
        load_definition(path)
    d = load_definition(path, mesh=(vertices, faces))
    ref = read_control_points(path, faces, vertices)
    assert d.n_vertices == len(vertices)
    np.testing.assert_array_equal(np.asarray(measure(d, vertices)), np.asarray(measure(ref, vertices)))


@pytest.mark.slow
def test_anny_population_measurements(mini_female):
    d = load_definition("anny")
    m = measure_batch(d, mini_female.vertices)
    assert m.shape == (20, 19) and np.isfinite(m).all()
    height = (mini_female.vertices[:, :, 2].max(1) - mini_female.vertices[:, :, 2].min(1)) * 1000
    np.testing.assert_allclose(m[:, 1], height, rtol=1e-5)
    assert (m[:, 0] > 35).all() and (m[:, 0] < 160).all()  # kg
    assert (m[:, 1] > 1400).all() and (m[:, 1] < 1950).all()
    # Adult ranges of each measurement as the release defines it (its real tables lie well inside them).
    lo = np.array([0, 0, 250, 700, 550, 750, 550, 600, 250, 550, 550, 800, 700, 400, 200, 120, 950, 280, 400])
    hi = np.array([0, 0, 500, 1600, 1600, 1700, 950, 1000, 500, 1000, 1500, 1700, 1500, 750, 550, 260, 1500, 550, 950])
    assert ((m[:, 2:] > lo[2:]) & (m[:, 2:] < hi[2:])).all(), m.min(0)


@pytest.mark.slow
def test_mirror_symmetry(mini_female):
    """Measuring a body's mirror image equals measuring the body with the mirrored definition."""
    import dataclasses

    from scipy.spatial import cKDTree

    from jaxbody.data.synth import mean_body

    d = load_definition("anny")
    t = mean_body("female")
    dist, mirror = cKDTree(t).query(t * [-1, 1, 1])
    assert np.median(dist) < 1e-4  # Anny's topology is left/right symmetric
    v = mini_female.vertices[0]
    mirrored = v[mirror] * np.array([-1, 1, 1], np.float32)
    d_mirror = dataclasses.replace(d, point_vertices=jnp.asarray(mirror[np.asarray(d.point_vertices)], jnp.int32))
    a = np.asarray(measure(d_mirror, v))
    b = np.asarray(measure(d, mirrored))
    np.testing.assert_allclose(a[1:], b[1:], rtol=1e-3, atol=0.5)
    assert a[0] == pytest.approx(b[0], rel=1e-3)
    # Torso girths are their own mirror images.
    c = np.asarray(measure(d, v))
    for name in ("chest", "natural_waist", "maximum_hip", "height"):
        i = MEASUREMENT_NAMES.index(name)
        assert c[i] == pytest.approx(b[i], rel=5e-3), name
