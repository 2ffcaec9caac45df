"""Carrying bodies between topologies (jaxbody.data.retopology)."""

from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from jaxbody.data.retopology import (
    blend,
    carry_bodies,
    read_correspondence,
    save_correspondence,
    surface_correspondence,
)
from jaxbody.errors import FileFormatError

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def spheres():
    src = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    dst = trimesh.creation.uv_sphere(radius=1.02, count=[24, 24])
    return (np.asarray(src.vertices), np.asarray(src.faces), np.asarray(dst.vertices), np.asarray(dst.vertex_normals))


def test_registered_body_comes_back_exactly(spheres):
    sv, sf, tv, tn = spheres
    c = surface_correspondence(tv, sv, sf, normals=tn)
    back = np.asarray(carry_bodies(c, jnp.asarray(sv, jnp.float32)))
    np.testing.assert_allclose(back, tv, atol=2e-6)
    # The offsets are the 2 cm between the two spheres, along the normal.
    np.testing.assert_allclose(np.linalg.norm(np.asarray(c.offsets)[0], axis=1), 0.02, atol=2e-3)


def test_carrying_commutes_with_a_rigid_motion(spheres):
    sv, sf, tv, tn = spheres
    c = surface_correspondence(tv, sv, sf, normals=tn)
    r = Rotation.from_rotvec([0.3, -1.1, 0.7]).as_matrix()
    t = np.array([0.5, -2.0, 1.0])
    moved = np.asarray(carry_bodies(c, jnp.asarray(sv @ r.T + t, jnp.float32)))
    np.testing.assert_allclose(moved, tv @ r.T + t, atol=2e-5)


def test_a_stretched_source_carries_the_target_onto_its_shape(spheres):
    sv, sf, tv, tn = spheres
    c = surface_correspondence(tv, sv, sf, normals=tn)
    scale = np.array([1.0, 0.6, 2.0])
    out = np.asarray(carry_bodies(c, jnp.asarray(sv * scale, jnp.float32)), np.float64)
    # On the ellipsoid's surface up to the 2 cm offset and the facets' chords.
    level = np.linalg.norm(out / scale, axis=1)
    assert np.abs(level - 1.0).max() < 0.05
    # A batch of any leading shape is carried at once, each body alike.
    both = np.asarray(carry_bodies(c, jnp.asarray(np.stack([sv, sv * scale])[None], jnp.float32)))
    assert both.shape == (1, 2, len(tv), 3)
    np.testing.assert_allclose(both[0, 1], out, atol=1e-5)


def test_blend_mixes_layers_per_vertex(spheres):
    sv, sf, tv, tn = spheres
    a = surface_correspondence(tv, sv, sf, normals=tn)
    b = surface_correspondence(tv * 1.05, sv, sf, normals=tn)
    w = np.linspace(0, 1, len(tv))
    mixed = blend([a, b], np.stack([w, 1 - w]))
    out = np.asarray(carry_bodies(mixed, jnp.asarray(sv, jnp.float32)))
    np.testing.assert_allclose(out, w[:, None] * tv + (1 - w[:, None]) * tv * 1.05, atol=1e-5)
    with pytest.raises(ValueError, match="sum to 1"):
        blend([a, b], np.stack([w, w]))
    with pytest.raises(ValueError, match="shape"):
        blend([a, b], np.ones((1, len(tv))))
    with pytest.raises(ValueError, match="single-layer"):
        blend([mixed, a], np.stack([w, 1 - w]))


def test_errors(spheres, tmp_path):
    sv, sf, tv, tn = spheres
    c = surface_correspondence(tv, sv, sf)
    with pytest.raises(ValueError, match="bodies must have shape"):
        carry_bodies(c, jnp.zeros((10, 3)))
    with pytest.raises(ValueError, match="finite"):
        surface_correspondence(np.full((2, 3), np.nan), sv, sf)
    path = save_correspondence(c, tmp_path / "c.npz", meta=dict(note="test"))
    back = read_correspondence(path)
    np.testing.assert_array_equal(np.asarray(back.corners), np.asarray(c.corners))
    np.testing.assert_allclose(np.asarray(back.offsets), np.asarray(c.offsets))
    # A correspondence whose corners point past the source mesh is refused whole (checksum rewritten).
    from jaxbody.data.container import write_container

    bad = {f: np.asarray(getattr(c, f)) for f in ("corners", "weights", "offsets", "shares")}
    bad["corners"] = bad["corners"] + len(sv)
    write_container(tmp_path / "bad.npz", "jaxbody.Correspondence", 1, dict(n_source_vertices=len(sv)), bad)
    with pytest.raises(FileFormatError, match="inconsistent"):
        read_correspondence(tmp_path / "bad.npz")


def test_shipped_anny_to_spring_correspondence():
    c = read_correspondence(ROOT / "jaxbody" / "data" / "anny_to_spring.npz")
    reg = np.load(ROOT / "tests" / "data" / "spring_mean_on_anny.npz")
    assert c.n_source_vertices == len(reg["vertices"]) and c.n_target_vertices == 12500
    shares = np.asarray(c.shares)
    assert shares.min() >= 0 and np.allclose(shares.sum(0), 1, atol=1e-5)
    # Anny registered to the SPRING mean, carried: a SPRING-topology body as tall as the release's mean.
    body = np.asarray(carry_bodies(c, jnp.asarray(reg["vertices"])))
    height_mm = 1000 * (body[:, 2].max() - body[:, 2].min())
    assert abs(height_mm - float(reg["release_values"][1])) < 15
