"""The extended measurement sheet (jaxbody.measurements.sheet): a tape's girth of a section against closed forms on
cylinders, tilted planes and boxes; on bodies, invariances, the 19 where they overlap, and every way to ask."""

from __future__ import annotations

import json
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest
import trimesh

from jaxbody.measurements.section import hull_perimeter, section_girth
from jaxbody.measurements.sheet import EXTENDED, EXTENDED_NAMES, measure_extended


def _edges(faces):
    return jnp.asarray(np.unique(np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), 1),
                                 axis=0))


def test_a_tape_round_a_square_and_a_circle():
    square = jnp.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5]])  # an inner point changes nothing
    assert float(hull_perimeter(square, jnp.ones(5, bool))) == pytest.approx(4.0, rel=1e-3)
    theta = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    circle = jnp.asarray(np.column_stack([np.cos(theta), np.sin(theta)]) * 0.2 + 5.0)
    assert float(hull_perimeter(circle, jnp.ones(400, bool))) == pytest.approx(2 * np.pi * 0.2, rel=1e-4)
    assert np.isnan(float(hull_perimeter(circle, jnp.zeros(400, bool))))


@pytest.mark.parametrize("tilt", [0.0, 25.0, 50.0])
def test_a_cylinders_section_is_its_polygon_or_ellipse(tilt):
    """A 96-gon prism of radius 0.1 m: a level cut is the polygon (perimeter 2 n r sin(pi / n)); a cut tilted
    by t is an ellipse of semi-axes r and r / cos t (Ramanujan's perimeter), drawn through the polygon."""
    n, r = 96, 0.1
    mesh = trimesh.creation.cylinder(radius=r, height=1.0, sections=n)
    v, f = jnp.asarray(mesh.vertices, jnp.float32), np.asarray(mesh.faces)
    t = np.radians(tilt)
    normal = jnp.array([np.sin(t), 0.0, np.cos(t)], jnp.float32)
    got = float(section_girth(v, _edges(f), jnp.array([0.0, 0.0, 0.05]), normal))
    a, b = r / np.cos(t), r
    h = ((a - b) / (a + b)) ** 2
    ellipse = np.pi * (a + b) * (1 + 3 * h / (10 + np.sqrt(4 - 3 * h)))
    expected = 2 * n * r * np.sin(np.pi / n) if tilt == 0 else ellipse
    assert got == pytest.approx(expected, rel=1e-4 if tilt == 0 else 5e-4)  # the 96-gon is 1.8e-4 inside the ellipse


def test_a_boxs_section_is_its_rectangle_and_an_empty_cut_is_nan():
    mesh = trimesh.creation.box(extents=(0.3, 0.2, 1.0))
    mesh = mesh.subdivide().subdivide()  # edges that cross a level cut, not only the box's vertical ones
    v, e = jnp.asarray(mesh.vertices, jnp.float32), _edges(np.asarray(mesh.faces))
    up = jnp.array([0.0, 0.0, 1.0])
    assert float(section_girth(v, e, jnp.array([0.0, 0.0, 0.13]), up)) == pytest.approx(1.0, rel=1e-3)
    assert np.isnan(float(section_girth(v, e, jnp.array([0.0, 0.0, 3.0]), up)))


@pytest.fixture(scope="module")
def bodies():
    """Ordinary and far bodies of both sexes from the shipped models, with their 19."""
    from jaxbody.model.file import load_model

    out = []
    for sex, requests in (("female", ({"height": 1650.0}, {"height": 1600.0, "weight": 110.0},
                                       {"height": 1500.0, "weight": 42.0})),
                          ("male", ({"height": 1780.0}, {"height": 1900.0, "weight": 90.0},
                                    {"height": 1600.0, "weight": 110.0}))):
        model = load_model(sex=sex)
        out += [model.reshape(r) for r in requests]
    return out


@pytest.mark.slow
def test_the_sheet_is_finite_ordered_and_moves_with_the_body(bodies):
    assert len(EXTENDED_NAMES) == 21 and len(EXTENDED_NAMES) + 19 >= 30
    assert all(iso for _, iso in EXTENDED.values())
    for body in bodies:
        e = body.extended
        assert list(e) == list(EXTENDED_NAMES) and all(np.isfinite(list(e.values())))
        assert e["underbust_girth"] <= e["bust_girth"] and e["waist_girth"] < e["hip_girth"]
        assert e["ankle_girth"] < e["calf_girth"] < e["mid_thigh_girth"] and e["elbow_girth"] < e["neck_base_girth"]
        assert e["knee_height"] < e["crotch_height"] < e["waist_height"] < e["cervical_height"] \
            < body.measured["height"]
        assert e["upper_arm_length"] < e["arm_length"]
        moved = np.asarray(measure_extended(body.vertices + np.array([0.4, -0.3, 0.2], np.float32)))
        np.testing.assert_allclose(moved, list(e.values()), atol=0.05)  # mm: translation changes nothing


@pytest.mark.slow
def test_the_sheet_agrees_with_the_19_where_they_overlap(bodies):
    """Other definitions of nearly the same thing: the release's paths (the 19) against the sheet's sections."""
    for body in bodies:
        e, m = body.extended, body.measured
        # A tape's hull of a level section against the release's path along the surface at its own level: the
        # hull is the shorter, by up to 11 % on the bodies of docs/measurement_sheet.md.
        for sheet, nineteen in (("waist_girth", "natural_waist"), ("hip_girth", "maximum_hip"),
                                ("bust_girth", "chest")):
            assert 0.87 * m[nineteen] < e[sheet] < 1.02 * m[nineteen], (sheet, e[sheet], m[nineteen])
        assert e["mid_thigh_girth"] < m["maximum_thigh"] * 1.02  # midway down the thigh: below its largest
        # The release's path runs from the waist's side over the hip and down the leg: longer than the height.
        assert 0.75 * m["outer_natural_waist_to_floor"] < e["waist_height"] < m["outer_natural_waist_to_floor"]
        assert e["crotch_height"] < m["crotch_knee_floor"]  # the path runs crotch to knee to floor: longer


@pytest.mark.slow
def test_a_batch_is_measured_as_its_bodies_and_other_shapes_are_refused(bodies):
    from jaxbody.model.file import load_model

    batch = load_model(sex="female").reshape({"height": [1650.0, 1500.0]})
    rows = np.asarray(measure_extended(batch.vertices))
    for i in range(2):
        np.testing.assert_allclose(rows[i], np.asarray(measure_extended(batch.vertices[i])), atol=0.05)
    np.testing.assert_allclose(batch.extended["bust_girth"], rows[:, 0], atol=1e-3)
    with pytest.raises(ValueError, match="Anny's topology"):
        measure_extended(np.zeros((100, 3)))


@pytest.mark.slow
def test_the_cli_measures_the_extended_sheet(tmp_path, bodies):
    body = bodies[0]
    path = body.save(tmp_path / "b.obj")
    out = subprocess.run([sys.executable, "-m", "jaxbody.cli", "measure", str(path), "--extended", "--json"],
                         capture_output=True, text=True, check=True)
    values = json.loads(out.stdout)
    assert len(values) == 40 and values["height"] == pytest.approx(body.measured["height"], abs=0.5)
    for k in EXTENDED_NAMES:
        assert values[k] == pytest.approx(body.extended[k], abs=0.5)


@pytest.mark.slow
def test_each_girth_is_trimeshs_section_of_its_part_round_scipys_hull(bodies):
    """An independent computation of each of the 12 girths on the body: trimesh cuts the part's triangles by the
    plane the sheet chose, scipy's ConvexHull takes the perimeter of the cut (a 2-D hull's ``area``)."""
    from scipy.spatial import ConvexHull

    from jaxbody.measurements.sheet import GIRTH_PARTS, part_edges, sheet_geometry

    parts = part_edges()
    for body in (bodies[0], bodies[3]):  # the ordinary woman and man
        planes, _ = sheet_geometry(body.vertices)
        faces = np.asarray(body.faces)
        for i, (origin, normal) in enumerate(planes):
            on = np.zeros(len(body.vertices), bool)
            on[np.unique(parts[GIRTH_PARTS[i]])] = True
            part = trimesh.Trimesh(body.vertices, faces[on[faces].all(1)], process=False)
            segments = trimesh.intersections.mesh_plane(part, normal, origin)
            n = normal / np.linalg.norm(normal)
            u = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
            u /= np.linalg.norm(u)
            points = segments.reshape(-1, 3) @ np.stack([u, np.cross(n, u)]).T
            name = EXTENDED_NAMES[i]
            assert body.extended[name] == pytest.approx(1000 * ConvexHull(points).area, rel=1e-4), name


@pytest.mark.slow
def test_bad_bodies_are_refused_and_an_overfull_section_is_nan(bodies):
    body = bodies[0]
    bad = body.vertices.copy()
    bad[7] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        measure_extended(bad)
    with pytest.raises(ValueError, match="units tall: the sheet measures a standing body in metres"):
        measure_extended(body.vertices * 1000.0)  # millimetres
    far = np.asarray(measure_extended(body.vertices.astype(np.float64) + 1e5))  # scanner coordinates
    np.testing.assert_allclose(far, list(body.extended.values()), atol=0.1)
    # More crossings than a section keeps: NaN, never a girth of the first ones.
    mesh = trimesh.creation.cylinder(radius=0.1, height=1.0, sections=2048)
    v, f = jnp.asarray(mesh.vertices, jnp.float32), np.asarray(mesh.faces)
    assert np.isnan(float(section_girth(v, _edges(f), jnp.array([0.0, 0.0, 0.05]), jnp.array([0.0, 0.0, 1.0]))))
