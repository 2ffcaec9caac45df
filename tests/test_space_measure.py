"""Exact mode's measurements lifted to the body space's coordinates (jaxbody.model.space_measure), and the
per-measurement path blocks of its Jacobian (jaxbody.model.exact_space)."""

import dataclasses
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbody.measurements import measure_batch
from jaxbody.measurements.measure import measure
from jaxbody.model import space_measure
from jaxbody.model.exact_space import path_blocks, path_jacobian
from jaxbody.model.space_measure import lift, lifted_jacobian, lifted_values, lifted_values_and_jacobian
from jaxbody.online import exact


@pytest.fixture(autouse=True)
def _own_cache(monkeypatch, tmp_path):
    """Each test its own cache folder: a lift stored by another test (or run) would be read, not built."""
    monkeypatch.setenv("JAXBODY_CACHE", str(tmp_path / "cache"))


def _with_fresh_space(model, method="local_all"):
    """The model with a copy of the method's space (the same arrays, a new object), as another process has."""
    fresh = dataclasses.replace(model.exact_spaces[method])
    return dataclasses.replace(model, exact_spaces={**model.exact_spaces, method: fresh})


def _coordinates(space, n, seed, scale=1.0):
    rng = np.random.default_rng(seed)
    return np.concatenate([np.ones((n, 1)), rng.normal(size=(n, space.directions.shape[0])) * scale],
                          1).astype(np.float32)


def _mesh(space, w):
    n_v = space.directions.shape[1]
    return np.asarray(space.offset).reshape(n_v, 3) + np.tensordot(w[1:], np.asarray(space.directions), 1)


def test_lifted_values_are_the_built_mesh_measured(mini_model):
    space = mini_model.exact_spaces["local_all"]
    lifted = lift(space)
    w = _coordinates(space, 6, 0, scale=1.5)
    # the bodies translated (the floor's shift): their measurements do not move, and the lifted ones match
    bodies = np.stack([_mesh(space, wi) for wi in w]) + np.array([0.3, -0.2, 0.9], np.float32)
    expected = measure_batch(space.definition, bodies)
    got = np.asarray(jax.vmap(lambda wi: lifted_values(lifted, space, wi))(jnp.asarray(w)))
    np.testing.assert_allclose(got[:, 1:], expected[:, 1:], atol=0.01)  # mm
    np.testing.assert_allclose(got[:, 0], expected[:, 0], atol=0.002)  # kg
    assert np.ptp(expected[:, 0]) > 5.0  # the bodies differ: the agreement is not one body's


def test_lifted_jacobian_is_the_derivative(mini_model):
    space = mini_model.exact_spaces["local_all"]
    lifted = lift(space)
    w = jnp.asarray(_coordinates(space, 1, 1)[0])
    got = np.asarray(lifted_jacobian(lifted, space, w, exact.HEIGHT_SOFTNESS))
    # Independent: forward-mode derivatives of measure() of the built mesh along random combinations of the
    # directions (a full jacfwd pushes every direction through the mesh: seconds).
    body = lambda u: jnp.asarray(_mesh(space, np.asarray(w))) + jnp.tensordot(u, space.directions, 1)  # noqa: E731
    combos = np.random.default_rng(2).normal(size=(6, len(w) - 1)).astype(np.float32)
    zero = jnp.zeros(len(w) - 1)
    truth = np.stack([np.asarray(jax.jvp(lambda u: measure(space.definition, body(u)), (zero,), (jnp.asarray(c),))[1])
                      for c in combos], 1)  # (19, 6)
    paths = [i for i, k in enumerate(space.definition.kinds) if k in ("open", "closed", "volume")]
    along = got @ combos.T
    np.testing.assert_allclose(along[paths], truth[paths], atol=1e-3 * float(np.abs(truth[paths]).max()))
    # the height row is the softened top and bottom (HEIGHT_SOFTNESS), the same as the mesh Jacobian's
    v = body(jnp.zeros(len(w) - 1))
    mesh = np.asarray(exact._jacobian(space.definition, v, space.directions, space.segment_index,
                                      space.segment_directions, space.incident, space.winding))
    np.testing.assert_allclose(got, mesh, atol=2e-3 * float(np.abs(mesh).max()))
    # exact mode's refresh rounds take both at once from shared products: the same two answers
    values, jac = lifted_values_and_jacobian(lifted, space, w, exact.HEIGHT_SOFTNESS)
    np.testing.assert_allclose(np.asarray(jac), got, rtol=1e-6, atol=1e-7 * float(np.abs(got).max()))
    np.testing.assert_allclose(np.asarray(values), np.asarray(lifted_values(lifted, space, w)), rtol=1e-6)


def test_path_blocks_sum_each_measurement_as_a_one_hot_product():
    rng = np.random.default_rng(3)
    owner = np.sort(rng.integers(2, 19, 200))
    owner[:5] = 18
    index = path_blocks(owner, len(owner))
    assert sorted(index[index < len(owner)].tolist()) == list(range(len(owner)))  # each point once
    tangent = rng.normal(size=(len(owner), 3)).astype(np.float32)
    motion = rng.normal(size=(7, len(owner), 3)).astype(np.float32)  # (U, P, 3)
    padded = np.concatenate([motion, np.zeros((7, 1, 3), np.float32)], 1)
    blocks = padded[:, index].reshape(7, 19, -1).transpose(1, 2, 0)
    expected = np.einsum("pm,pd,upd->mu", np.eye(19)[owner], tangent, motion)
    np.testing.assert_allclose(np.asarray(path_jacobian(jnp.asarray(index), jnp.asarray(blocks),
                                                        jnp.asarray(tangent))), expected, atol=1e-4)
    assert np.all(expected[:2] == 0)


def test_a_lift_passed_in_is_used_for_a_small_batch(mini_model, monkeypatch):
    space = mini_model.exact_spaces["local_all"]
    lifted = lift(space)
    calls = []
    monkeypatch.setattr(space_measure, "lift", lambda s: calls.append(s) or lift(s))
    rows = np.asarray(mini_model.test_measurements)[:3]
    passed = exact.exact_vertices(mini_model, rows, lifted=lifted)
    assert calls == []  # fewer than LIFT_FROM requests, and a lift given: none built
    alone = exact.exact_vertices(mini_model, rows)
    np.testing.assert_allclose(np.asarray(passed.vertices), np.asarray(alone.vertices), atol=2e-5)


@pytest.mark.slow
def test_a_lifted_batch_answers_as_the_mesh_path(mini_model, monkeypatch):
    truth = np.asarray(mini_model.test_measurements)
    rng = np.random.default_rng(0)
    rows = truth[rng.integers(0, len(truth), exact.LIFT_FROM)]
    meet = np.zeros(rows.shape, bool)
    meet[:, [0, 1, 3]] = True
    rows = np.asarray(mini_model.imputer.impute(np.where(meet, rows, np.nan)).values)
    calls = []
    monkeypatch.setattr(space_measure, "lift", lambda s: calls.append(s) or lift(s))
    model = _with_fresh_space(mini_model)
    lifted = exact.exact_vertices(model, rows, meet=meet)  # a batch of LIFT_FROM: lifted
    assert len(calls) == 1
    again = exact.exact_vertices(model, rows, meet=meet)
    assert len(calls) == 1  # the lift the first call stored, read
    np.testing.assert_array_equal(np.asarray(again.vertices), np.asarray(lifted.vertices))
    monkeypatch.setattr(exact, "LIFT_FROM", 10**9)
    mesh = exact.exact_vertices(model, rows, meet=meet)
    np.testing.assert_allclose(np.asarray(lifted.vertices), np.asarray(mesh.vertices), atol=2e-5)  # metres
    measured = measure_batch(mini_model.definition, np.asarray(lifted.vertices))
    assert (np.abs(measured - rows)[meet.nonzero()] / np.broadcast_to(exact.UNITS, rows.shape)[meet.nonzero()]
            ).max() <= exact.TOLERANCE
    np.testing.assert_allclose(np.asarray(lifted.measured), measured, atol=0.02)


def test_kept_lift_is_the_lift_built_once_per_space(mini_model, monkeypatch):
    calls = []
    monkeypatch.setattr(space_measure, "lift", lambda s: calls.append(s) or lift(s))
    model = _with_fresh_space(mini_model)
    space = model.exact_spaces["local_all"]
    kept = space_measure.kept_lift(space)
    space_measure.kept_lift(space)
    space_measure.kept_lift(mini_model.exact_spaces["local_all"])  # the same arrays: the same stored lift
    assert len(calls) == 1
    rfe = _with_fresh_space(mini_model, "rfe").exact_spaces["rfe"]
    other = space_measure.kept_lift(rfe)
    assert len(calls) == 2  # each space its own
    np.testing.assert_array_equal(np.asarray(other.volume), np.asarray(lift(rfe).volume))
    assert not np.array_equal(np.asarray(other.volume), np.asarray(kept.volume))
    for a, b in zip(jax.tree_util.tree_leaves(kept), jax.tree_util.tree_leaves(lift(space))):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_a_foreign_lift_and_an_open_surface_are_refused(mini_model):
    import dataclasses

    rows = np.asarray(mini_model.test_measurements)[:2]
    with pytest.raises(ValueError, match="not the lift of this model's 'local_all' space"):
        exact.exact_vertices(mini_model, rows, lifted=lift(mini_model.exact_spaces["rfe"]))
    space = mini_model.exact_spaces["local_all"]
    d = space.definition
    opened = dataclasses.replace(space, definition=dataclasses.replace(d, volume_faces=d.volume_faces[1:]))
    with pytest.raises(ValueError, match="do not close"):
        lift(opened)


def test_kept_lift_is_stored_and_read_back(mini_model, monkeypatch, tmp_path):
    monkeypatch.setenv("JAXBODY_CACHE", str(tmp_path))
    monkeypatch.setattr(space_measure, "_STORED", 2)
    calls = []
    monkeypatch.setattr(space_measure, "lift", lambda s: calls.append(1) or lift(s))
    built = space_measure.kept_lift(_with_fresh_space(mini_model).exact_spaces["local_all"])
    stored = list((tmp_path / "lifts").glob("*.npz"))
    assert len(calls) == 1 and len(stored) == 1
    read = space_measure.kept_lift(_with_fresh_space(mini_model).exact_spaces["local_all"])  # another process's
    assert len(calls) == 1  # read, not built
    for a, b in zip(jax.tree_util.tree_leaves(built), jax.tree_util.tree_leaves(read)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    space_measure.kept_lift(_with_fresh_space(mini_model, "rfe").exact_spaces["rfe"])
    assert len(calls) == 2 and len(list((tmp_path / "lifts").glob("*.npz"))) == 2  # another space, its own file
    os.utime(stored[0], (1, 1))  # the first file long unused: the next store removes it
    space_measure.kept_lift(_with_fresh_space(mini_model, "global").exact_spaces["global"])
    left = list((tmp_path / "lifts").glob("*.npz"))
    assert len(left) == 2 and stored[0] not in left  # at most _STORED kept, the least recently used gone


def test_reading_a_stored_lift_marks_it_recently_used(mini_model, monkeypatch, tmp_path):
    monkeypatch.setenv("JAXBODY_CACHE", str(tmp_path))
    space_measure.kept_lift(_with_fresh_space(mini_model).exact_spaces["local_all"])
    (path,) = (tmp_path / "lifts").glob("*.npz")
    os.utime(path, (1, 1))
    space_measure.kept_lift(_with_fresh_space(mini_model).exact_spaces["local_all"])  # read
    assert path.stat().st_mtime > 1e9


@pytest.mark.parametrize("damage", ["truncated", "a flipped byte", "wrong shape", "a bare array", "not an archive",
                                    "other extremes"])
def test_a_damaged_stored_lift_is_built_again(mini_model, monkeypatch, tmp_path, damage):
    monkeypatch.setenv("JAXBODY_CACHE", str(tmp_path))
    space_measure.kept_lift(_with_fresh_space(mini_model).exact_spaces["local_all"])
    (path,) = (tmp_path / "lifts").glob("*.npz")
    if damage == "truncated":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    elif damage == "a flipped byte":  # inside the volume's data: only the archive's CRC sees it
        data = bytearray(path.read_bytes())
        data[len(data) // 2] ^= 0xFF
        path.write_bytes(bytes(data))
    elif damage == "a bare array":  # a .npy under the name: np.load returns an array, not an archive
        with open(path, "wb") as fh:
            np.save(fh, np.zeros(3, np.float32))
    elif damage == "other extremes":  # the right shapes, the heights of other vertices (another band's rule)
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
        np.savez(path, **(arrays | {"extremes": arrays["extremes"] + 1}))
    elif damage == "wrong shape":
        np.savez(path, points=np.zeros((2, 3, 3), np.float32), heights=np.zeros((2, 3), np.float32),
                 volume=np.zeros((2, 2, 2), np.float32))
    else:
        path.write_bytes(b"not a lift")
    calls = []
    monkeypatch.setattr(space_measure, "lift", lambda s: calls.append(1) or lift(s))
    space = _with_fresh_space(mini_model).exact_spaces["local_all"]
    got = space_measure.kept_lift(space)
    assert len(calls) == 1  # built again, and written over the damaged file
    np.testing.assert_array_equal(np.asarray(got.volume), np.asarray(lift(space).volume))
    with np.load(path) as z:
        np.testing.assert_array_equal(z["volume"], np.asarray(got.volume))


def test_a_cache_that_cannot_be_written_only_costs_the_build(mini_model, monkeypatch, tmp_path):
    blocked = tmp_path / "file"
    blocked.write_text("a file where the cache folder would be")
    monkeypatch.setenv("JAXBODY_CACHE", str(blocked))
    space = _with_fresh_space(mini_model).exact_spaces["local_all"]
    got = space_measure.kept_lift(space)
    np.testing.assert_array_equal(np.asarray(got.volume), np.asarray(lift(space).volume))
    assert blocked.read_text() == "a file where the cache folder would be"  # untouched


def test_no_cache_folder_to_name_builds_the_lift_and_writes_nothing(mini_model, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("JAXBODY_CACHE", "relative/cache")  # as ~ with no home resolves: nothing written here
    space = _with_fresh_space(mini_model).exact_spaces["local_all"]
    assert space_measure.lift_path(space) is None
    got = space_measure.kept_lift(space)
    np.testing.assert_array_equal(np.asarray(got.volume), np.asarray(lift(space).volume))
    assert not (tmp_path / "relative").exists()


def test_training_stores_the_default_lift_that_later_loads_read(mini_model_path, monkeypatch, tmp_path):
    from jaxbody.model.file import load_model
    from jaxbody.training.pipeline import store_default_lift

    monkeypatch.setenv("JAXBODY_CACHE", str(tmp_path))
    stored = store_default_lift(mini_model_path)
    assert stored is not None and stored.parent == tmp_path / "lifts" and stored.exists()
    calls = []
    monkeypatch.setattr(space_measure, "lift", lambda s: calls.append(1) or lift(s))
    model = load_model(mini_model_path)  # a later process: the model assembled again from its file
    read = space_measure.kept_lift(model.exact_spaces["local_all"])
    assert calls == []  # read, not built
    np.testing.assert_allclose(np.asarray(read.volume), np.asarray(lift(model.exact_spaces["local_all"]).volume),
                               rtol=0, atol=1e-9)


def test_only_the_default_models_store_their_lift(monkeypatch, tmp_path):
    from jaxbody.training import pipeline

    monkeypatch.setattr(pipeline, "config_dataset", lambda cfg, sex, **kw: (None, None, None))
    monkeypatch.setattr(pipeline, "train", lambda *a, **kw: "model")
    monkeypatch.setattr(pipeline, "save_model", lambda model, path: None)
    monkeypatch.setattr(pipeline, "default_model_path", lambda sex: tmp_path / f"model-{sex}.npz")
    stored = []
    monkeypatch.setattr(pipeline, "store_default_lift", stored.append)
    pipeline.train_from_config("quick", tmp_path / "elsewhere", progress=False, log=lambda *a: None)
    assert stored == []  # a model written to a folder of the user's: its first large batch builds the lift
    pipeline.train_from_config("quick", progress=False, log=lambda *a: None)
    assert stored == [tmp_path / "model-female.npz", tmp_path / "model-male.npz"]


def test_the_lift_keeps_the_heights_of_the_candidate_extremes(mini_model):
    space = mini_model.exact_spaces["local_all"]
    lifted = lift(space)
    ends = np.asarray(lifted.extremes)
    z = np.asarray(space.offset).reshape(-1, 3)[:, 2]
    assert 0 < len(ends) < len(z) // 2
    assert z.argmax() in ends and z.argmin() in ends
    assert z[ends].min() == z.min() and np.all((z[ends] >= z.max() - space_measure.EXTREME_BAND)
                                               | (z[ends] <= z.min() + space_measure.EXTREME_BAND))
    np.testing.assert_array_equal(np.asarray(lifted.heights[1]), np.asarray(space.directions[0, ends, 2]))


def test_an_answer_whose_top_left_the_candidates_is_judged_by_its_built_height(mini_model):
    # A lift whose candidates miss the crown (the top band swapped for the waist's vertices) reads every body
    # too short; the answer's height and residual come from the built body all the same.
    space = mini_model.exact_spaces["local_all"]
    full = lift(space)
    z = np.asarray(space.offset).reshape(-1, 3)[:, 2]
    wrong = np.nonzero((z <= z.min() + space_measure.EXTREME_BAND) | (np.abs(z - np.median(z)) < 0.02))[0]
    n_v = space.directions.shape[1]
    heights = np.concatenate([np.asarray(space.offset).reshape(1, n_v, 3),
                              np.asarray(space.directions)])[:, wrong, 2]
    blind = space_measure.SpaceMeasure(full.points, jnp.asarray(heights), full.volume, jnp.asarray(wrong))
    rows = np.asarray(mini_model.test_measurements)[:4]
    out = exact.exact_vertices(mini_model, rows, lifted=blind, local=False, throw=False)
    built = measure_batch(mini_model.definition, np.asarray(out.vertices))
    height = list(space.definition.kinds).index("vertical_extent")
    np.testing.assert_allclose(np.asarray(out.measured)[:, height], built[:, height], atol=0.01)  # mm
    miss = np.abs(built[:, height] - rows[:, height])
    assert miss.min() > 10 * exact.TOLERANCE  # it aimed the waist at the crown's height: far off, and said so
    assert np.all(np.asarray(out.residual) >= miss - 1e-3)
    with pytest.raises(exact.ConvergenceError, match="could not be met"):
        exact.exact_vertices(mini_model, rows, lifted=blind, local=False)


def test_a_lift_that_cannot_be_stored_does_not_stop_training(monkeypatch, tmp_path):
    from jaxbody.training import pipeline

    monkeypatch.setattr(pipeline, "config_dataset", lambda cfg, sex, **kw: (None, None, None))
    monkeypatch.setattr(pipeline, "train", lambda *a, **kw: "model")
    monkeypatch.setattr(pipeline, "save_model", lambda model, path: None)
    monkeypatch.setattr(pipeline, "default_model_path", lambda sex: tmp_path / f"model-{sex}.npz")

    def fails(path):
        raise ValueError("the definition's volume faces do not close")

    monkeypatch.setattr(pipeline, "store_default_lift", fails)
    said = []
    paths = pipeline.train_from_config("quick", progress=False, log=said.append)
    assert paths == [tmp_path / "model-female.npz", tmp_path / "model-male.npz"]  # both sexes trained
    assert sum("lift not stored (the definition's volume faces do not close)" in s for s in said) == 2
