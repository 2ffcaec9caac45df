"""The crease score: folds against a reference body of the same topology."""

import numpy as np
import pytest

from jaxbody.data.creases import CREASE_LIMIT, crease_scores
from jaxbody.data.mesh_graph import face_pairs


def _grid(n=11):
    """A flat n x n vertex grid in the z = 0 plane, two triangles a cell."""
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    v = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], axis=1)
    i = np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None, :]
    i = i.ravel()
    faces = np.concatenate([np.stack([i, i + n, i + 1], 1), np.stack([i + 1, i + n, i + n + 1], 1)])
    return v, faces


def test_interior_edges_of_a_grid():
    v, faces = _grid(11)
    # Of a 10 x 10 cell grid's 320 edges, the 40 on the border have one face.
    pairs = face_pairs(faces, len(v))
    assert pairs.shape == (280, 2) and (pairs[:, 0] != pairs[:, 1]).all()


def test_a_fold_is_counted_and_a_smooth_bend_is_not():
    v, faces = _grid(11)
    folded = v.copy()
    right = v[:, 0] > 0.5 + 1e-9  # fold the grid by 90 degrees along the line x = 0.5
    folded[right, 2] = folded[right, 0] - 0.5
    folded[right, 0] = 0.5
    pairs = face_pairs(faces, len(v))
    # The fold line's edges: the 10 grid edges on x = 0.5, each between two faces on either side.
    score = crease_scores(folded, faces, v)
    assert score == pytest.approx(10 / len(pairs) * 1e4)
    bent = v.copy()
    bent[:, 2] = 0.05 * np.sin(np.pi * v[:, 0])  # a gentle curve: no edge bends 30 degrees
    assert crease_scores(bent, faces, v) == 0
    # Measured against the folded body itself, the fold is the reference: nothing sharper.
    assert crease_scores(folded, faces, folded) == 0


def test_rigid_motion_and_batches():
    v, faces = _grid(9)
    folded = v.copy()
    folded[v[:, 0] > 0.5, 2] = 0.6 * (v[v[:, 0] > 0.5, 0] - 0.5) / 0.125  # a steep kink
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    moved = folded @ q.T + np.array([1.0, -2.0, 0.5])
    one = crease_scores(folded, faces, v)
    assert one > 0
    np.testing.assert_allclose(crease_scores(moved, faces, v), one)
    np.testing.assert_allclose(crease_scores(np.stack([v, folded, moved]), faces, v), [0, one, one])
    assert CREASE_LIMIT > 0


def test_bad_input_is_refused():
    v, faces = _grid(5)
    with pytest.raises(ValueError, match="share one"):
        crease_scores(v[:-1], faces, v)
    with pytest.raises(ValueError, match="outside"):
        crease_scores(v, faces + 100, v)
    with pytest.raises(ValueError, match=r"\(F, 3\)"):
        crease_scores(v, faces[:, :2], v)
