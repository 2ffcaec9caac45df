"""Carrying measurement definitions between topologies (jaxbody.measurements.transfer)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from jaxbody.data.mesh_graph import closed_surface
from jaxbody.data.surface import closest_surface_points
from jaxbody.measurements import MEASUREMENT_NAMES, load_definition, measure
from jaxbody.measurements.definition import MeasurementDefinition
from jaxbody.measurements.transfer import carry_definition
from tests.conftest import cylinder, icosphere

DATA = Path(__file__).resolve().parent / "data"


def _sheet(z, flip=False, n=6, size=0.2):
    """A flat triangulated square at height z, facing +z (or -z when flipped)."""
    g = np.linspace(-size, size, n)
    xx, yy = np.meshgrid(g, g)
    v = np.column_stack([xx.ravel(), yy.ravel(), np.full(n * n, z)])
    f = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, i * n + j + 1, (i + 1) * n + j, (i + 1) * n + j + 1
            f += [(a, b, d), (a, d, c)]
    f = np.array(f)
    return v, (f[:, ::-1] if flip else f)


def test_closest_point_lands_on_the_known_foot():
    v, f = _sheet(0.0)
    pts = np.array([[0.013, -0.071, 0.05], [0.1, 0.02, -0.03], [0.5, 0.0, 0.0]])  # the last beyond the edge
    corners, weights, dist = closest_surface_points(pts, v, f)
    foot = np.einsum("pk,pkd->pd", weights, v[corners])
    np.testing.assert_allclose(foot[:2], [[0.013, -0.071, 0.0], [0.1, 0.02, 0.0]], atol=1e-12)
    np.testing.assert_allclose(dist[:2], [0.05, 0.03], atol=1e-12)
    np.testing.assert_allclose(foot[2], [0.2, 0.0, 0.0], atol=1e-12)  # clamped to the sheet's edge
    assert (weights >= 0).all() and np.allclose(weights.sum(1), 1.0)


def test_closest_point_on_a_cylinder_matches_a_search_over_every_triangle():
    import trimesh

    v, f = cylinder(radius=0.1, n=64)
    rng = np.random.default_rng(0)
    theta = rng.uniform(0, 2 * np.pi, 40)
    rad = rng.uniform(0.02, 0.2, 40)
    pts = np.column_stack([rad * np.cos(theta), rad * np.sin(theta), rng.uniform(-0.1, 1.1, 40)])
    corners, weights, dist = closest_surface_points(pts, v, f)
    foot = np.einsum("pk,pkd->pd", weights, v[corners])
    tri = v[f]
    every = np.stack([trimesh.triangles.closest_point(tri, np.repeat(p[None], len(f), 0)) for p in pts])
    best = np.linalg.norm(every - pts[:, None], axis=2).min(1)
    np.testing.assert_allclose(dist, best, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(foot - pts, axis=1), dist, atol=1e-12)


def test_normals_keep_a_point_on_the_surface_facing_its_way():
    """A point between two sheets lands on the nearer one, unless that one faces the other way."""
    va, fa = _sheet(0.0)
    vb, fb = _sheet(0.004, flip=True)
    v, f = np.concatenate([va, vb]), np.concatenate([fa, fb + len(va)])
    p = np.array([[0.01, 0.02, 0.003]])
    _, w, d = closest_surface_points(p, v, f)
    assert d[0] == pytest.approx(0.001)
    c, w, d = closest_surface_points(p, v, f, normals=np.array([[0.0, 0.0, 1.0]]))
    assert d[0] == pytest.approx(0.003)
    assert (c[0] < len(va)).all()


def _sphere_definition(v, f, loops):
    """A definition on a sphere: weight and height as in Anny's, the lengths given as (name, kind, vertex ids)."""
    kinds = ["open"] * 19
    kinds[0], kinds[1] = "volume", "vertical_extent"
    pv, nxt, pm = [], [], []
    for name, kind, ids in loops:
        m = MEASUREMENT_NAMES.index(name)
        kinds[m] = kind
        start = len(pv)
        pv += [[i, i, i] for i in ids]
        pm += [m] * len(ids)
        nxt += list(range(start + 1, len(pv))) + [start if kind == "closed" else len(pv) - 1]
    return MeasurementDefinition(
        point_vertices=np.array(pv, np.int32), point_weights=np.tile(np.float32([1, 0, 0]), (len(pv), 1)),
        point_next=np.array(nxt, np.int32), point_measurement=np.array(pm, np.int32),
        plane_basis=np.zeros((19, 2, 3), np.float32), volume_faces=closed_surface(f, len(v)), n_vertices=len(v),
        kinds=tuple(kinds), density=1000.0, topology="sphere")


def test_a_path_carried_to_another_topology_keeps_its_length():
    """An equator loop and a meridian arc of a fine sphere, carried onto a coarse one."""
    r = 0.3
    vs, fs = icosphere(subdivisions=4, radius=r)
    vt, ft = icosphere(subdivisions=3, radius=r)
    theta = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    equator = np.column_stack([r * np.cos(theta), r * np.sin(theta), np.full(200, r)])
    phi = np.linspace(0, np.pi / 2, 60)
    meridian = np.column_stack([r * np.sin(phi), np.zeros(60), r + r * np.cos(phi)])
    # The source paths as vertices of their own: appended to the fine sphere, not part of any face.
    vs2 = np.concatenate([vs, equator, meridian])
    n0 = len(vs)
    source = _sphere_definition(vs2, fs, [("chest", "closed", list(range(n0, n0 + 200))),
                                          ("neck", "open", list(range(n0 + 200, n0 + 260)))])
    keep = _sphere_definition(vt, ft, [])
    carried, report = carry_definition(source, vs2, fs, vt, ft, keep)
    values = np.asarray(measure(carried, vt.astype(np.float32)))
    chest, neck = MEASUREMENT_NAMES.index("chest"), MEASUREMENT_NAMES.index("neck")
    assert carried.kinds[chest] == "closed" and carried.kinds[neck] == "open"
    assert carried.kinds[0] == "volume" and carried.kinds[1] == "vertical_extent"
    # On the coarse sphere the paths run just inside the true circle (its chords are about 1 % short).
    assert values[chest] == pytest.approx(2 * np.pi * r * 1000, rel=0.015)
    assert values[neck] == pytest.approx(np.pi * r / 2 * 1000, rel=0.015)
    assert values[1] == pytest.approx(np.ptp(vt[:, 2]) * 1000, rel=1e-5)  # height kept: the target's own extent
    assert report[chest]["gap"].max() < 0.01 * r
    with pytest.raises(ValueError, match="vertices"):
        carry_definition(source, vs2, fs, vt[:-1], ft, keep)
    # A path of the target's own, kept instead of carried (the shipped definition's wrist and sleeves).
    own = (np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2]]), np.tile([1.0, 0.0, 0.0], (3, 1)))
    kept, report = carry_definition(source, vs2, fs, vt, ft, keep, native={neck: own})
    on = np.asarray(kept.point_measurement) == neck
    np.testing.assert_array_equal(np.asarray(kept.point_vertices)[on], own[0])
    assert report[neck]["how"].startswith("kept")
    seg = np.linalg.norm(np.diff(vt[:3], axis=0), axis=1).sum() * 1000
    assert float(measure(kept, vt.astype(np.float32))[neck]) == pytest.approx(seg, rel=1e-5)


@pytest.mark.parametrize("sex", ["female", "male"])
def test_shipped_definition_on_its_registered_body_reads_the_release_values(sex):
    """Each sex's registered SPRING mean (tests/data, tools/derive_anny_definition.py: fit, then tightened onto the
    mean mesh) measured by that sex's shipped definition reads the release's values on the mean mesh: within 3 mm
    on average over the 14 carried paths (the goal of docs/definition_transfer.md), each within 7 mm; circular
    (the points were projected onto this body), so it bounds the projection and the registration's residual."""
    data = np.load(DATA / f"definition_registration_{sex}.npz")
    values = np.asarray(measure(load_definition("anny", sex=sex), data["vertices"]))
    carried = [i for i, k in enumerate(MEASUREMENT_NAMES)
               if k not in ("weight", "height", "wrist", "neck_shoulder_elbow_wrist", "shoulder_to_midhand")]
    diff = np.abs(values - data["release_values"])[carried]
    assert diff.mean() < 3.0 and diff.max() < 7.0, dict(zip(np.array(MEASUREMENT_NAMES)[carried], diff.round(1)))


def test_stored_release_values_are_the_release_files(spring_dir, spring_mean):
    v, f = spring_mean
    release = load_definition(spring_dir / "body_control_points.txt", mesh=(v, f))
    stored = np.load(DATA / "spring_mean_on_anny.npz")["release_values"]
    np.testing.assert_allclose(np.asarray(measure(release, np.asarray(v, np.float32))), stored, rtol=1e-5)
