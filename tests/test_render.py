"""The figures' offscreen rasterizer (jaxbody.evaluation.render): coverage, occlusion, and its per-face sampling
against a uniformly dense one."""

import numpy as np
import pytest

from jaxbody.evaluation.render import contact_sheet, labelled, render

WHITE = np.array([255, 255, 255])


def _square(x0, x1, z0, z1, y):
    """Two triangles in the plane y (facing the camera, which looks along +y at azimuth 0)."""
    v = np.array([[x0, y, z0], [x1, y, z0], [x1, y, z1], [x0, y, z1]], float)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def test_a_square_covers_its_pixels_and_nothing_else():
    v, f = _square(0.2, 0.6, 0.3, 0.7, 0.0)
    image = render(v, f, height_px=10, extent=(0.0, 1.0, 0.0, 1.0))
    assert image.shape == (10, 10, 3)
    body = (image != WHITE).any(2)
    assert body[3:7, 2:6].all()  # the pixels wholly inside (rows from the top: z 0.7 -> row 3)
    outside = np.ones_like(body)
    outside[2:8, 1:7] = False  # its rim may touch the rows and columns beside (a float's rounding)
    assert not body[outside].any()


def test_the_nearer_surface_wins_whatever_the_face_order():
    near, f = _square(0.1, 0.9, 0.1, 0.9, -0.5)  # nearer the camera (-y is the front)
    far, _ = _square(0.1, 0.9, 0.1, 0.9, 0.5)
    colors = np.array([[1.0, 0, 0]] * 4 + [[0, 0, 1.0]] * 4)
    for v, c, ff in ((np.concatenate([near, far]), colors, np.concatenate([f, f + 4])),
                     (np.concatenate([far, near]), colors[::-1], np.concatenate([f, f + 4]))):
        image = render(v, ff, height_px=20, extent=(0.0, 1.0, 0.0, 1.0), vertex_colors=c).astype(int)
        inner = image[4:16, 4:16].reshape(-1, 3)
        assert (inner[:, 0] > 0).all() and (inner[:, 2] == 0).all()  # red (near) only: shaded, never blue


@pytest.mark.parametrize("azimuth", [0.0, 37.0])
def test_per_face_sampling_covers_what_a_uniformly_dense_grid_covers(azimuth):
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=4)  # faces of 6 to 22 samples an edge here: grids differ
    v = mesh.vertices * [0.3, 0.2, 0.9] + [0, 0, 1.0]
    v[v[:, 2] > 1.5] *= [1.0, 1.0, 1.02]  # a few stretched faces beside small ones
    extent = (-0.5, 0.5, -0.05, 2.0)
    fast = render(v, mesh.faces, height_px=300, azimuth_deg=azimuth, extent=extent)
    dense = render(v, mesh.faces, height_px=300, azimuth_deg=azimuth, extent=extent, samples_per_edge=24)
    a, b = (fast != WHITE).any(2), (dense != WHITE).any(2)
    assert b.sum() > 10_000
    assert (a != b).sum() <= 0.01 * b.sum()
    padded = np.pad(b, 1, constant_values=False)
    inside = np.ones_like(b)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            inside &= padded[dy:dy + b.shape[0], dx:dx + b.shape[1]]
    assert not ((a != b) & inside).any()  # silhouette pixels only: each beside the background
    shade = np.abs(fast.astype(int) - dense.astype(int)).max(2)[a & b]
    assert np.median(shade) <= 2  # the same faces seen, shaded alike


def test_contact_sheet_aligns_bottoms_and_labels_add_a_strip():
    small, tall = np.zeros((5, 3, 3), np.uint8), np.zeros((8, 2, 3), np.uint8)
    sheet = contact_sheet([small, tall])
    assert sheet.shape == (8, 5, 3)
    assert (sheet[:3, :3] == 255).all() and (sheet[3:, :3] == 0).all() and (sheet[:, 3:] == 0).all()
    out = labelled(tall, "a\nb")
    assert out.shape == (8 + 16 * 2 + 8, 2, 3) and (out[:8] == 0).all()
