"""The self-intersection test of body meshes (jaxbody.data.intersection)."""

from __future__ import annotations

import numpy as np

from jaxbody.data.intersection import sunk_vertices, winding_numbers
from tests.conftest import icosphere


def test_winding_number_is_one_inside_and_zero_outside():
    v, f = icosphere(subdivisions=3, radius=0.3)
    inside = np.array([[0.0, 0.0, 0.3], [0.1, -0.05, 0.25]])
    outside = np.array([[0.0, 0.0, 0.7], [0.5, 0.0, 0.3]])
    w = winding_numbers(np.concatenate([inside, outside]), v, f)
    np.testing.assert_allclose(w, [1, 1, 0, 0], atol=1e-4)


def test_sunk_vertices_are_those_inside_another_part():
    v, f = icosphere(subdivisions=3, radius=0.3)
    assert not sunk_vertices(v, f).any()  # one sphere: nothing sunk
    moved = v + [0.4, 0.0, 0.0]  # a second sphere overlapping the first
    both, faces = np.concatenate([v, moved]), np.concatenate([f, f + len(v)])
    sunk = sunk_vertices(both, faces)
    centre = np.array([0.0, 0.0, 0.3])
    expected = np.concatenate([np.linalg.norm(v - centre - [0.4, 0, 0], axis=1) < 0.3 - 0.003,
                               np.linalg.norm(moved - centre, axis=1) < 0.3 - 0.003])
    assert sunk[expected].all()
    far = np.concatenate([np.linalg.norm(v - centre - [0.4, 0, 0], axis=1) > 0.3 + 0.003,
                          np.linalg.norm(moved - centre, axis=1) > 0.3 + 0.003])
    assert not sunk[far].any()
