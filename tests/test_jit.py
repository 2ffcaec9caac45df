"""jit hygiene: a second call with other values (and, for batched loops, another batch size) compiles nothing."""

import contextlib
import logging

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from .conftest import cylinder, icosphere


@contextlib.contextmanager
def compilations():
    """Collect the names of the functions XLA compiles inside the block."""
    names: list[str] = []

    class Collect(logging.Handler):
        def emit(self, record):
            msg = record.getMessage()
            if msg.startswith("Compiling "):
                names.append(msg.split(" ")[1])

    handler, logger = Collect(), logging.getLogger("jax")
    level = logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.DEBUG)
    try:
        with jax.log_compiles():
            yield names
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)


def twice(first, second):
    """Compilations of the first call, and of a second one after it."""
    with compilations() as a:
        first()
    with compilations() as b:
        second()
    return a, b


def test_facet_maps_and_selector_compile_once():
    from jaxbody.training.facet_maps import fit_facet_maps
    from jaxbody.training.selector import rfe_masks

    rng = np.random.default_rng(0)
    x = rng.normal(size=(40, 19))
    q = rng.normal(size=(40, 30, 3, 3)).astype(np.float32)
    m = rfe_masks(x, np.linalg.det(q), 9)
    a, b = twice(lambda: fit_facet_maps(x, q, m, ridge=0.0), lambda: fit_facet_maps(x, q, m, ridge=0.3))
    assert any("_solve_all" in n for n in a) and b == []
    a, b = twice(lambda: rfe_masks(x, np.linalg.det(q), 9), lambda: rfe_masks(x + 1.0, np.linalg.det(q) * 2, 9))
    assert b == []


def test_vertex_solve_compiles_once_across_tolerances():
    from jaxbody.deformation.vertex_solve import make_solver, right_hand_side, solve_displacements

    v, f = icosphere(3)
    solver = make_solver(v, f)
    rhs = right_hand_side(solver, jnp.asarray(0.01 * np.random.default_rng(0).normal(size=(len(f), 3, 3)),
                                              jnp.float32))
    a, b = twice(lambda: solve_displacements(solver, rhs, tol=1e-6),
                 lambda: solve_displacements(solver, rhs, tol=1e-5, maxiter=4000))
    assert any("_cg" in n for n in a) and b == []


def test_imputer_compiles_once_across_tolerances():
    from jaxbody.model.imputer import Imputer

    rng = np.random.default_rng(0)
    imp = Imputer.fit(rng.normal(size=(200, 19)) @ rng.normal(size=(19, 19)) + 1000.0)
    q = np.where(np.arange(19) < 4, 1000.0, np.nan)[None].repeat(3, 0)
    a, b = twice(lambda: imp.impute(q, tol=1e-5, check=False),
                 lambda: imp.impute(q + 1.0, tol=1e-6, max_iter=30, check=False))
    assert any("impute_batch" in n for n in a) and b == []
    # Batches of 3, 5 and 7 queries share one padded shape: after the first, nothing compiles.
    _, later = twice(lambda: imp.impute(np.repeat(q[:1], 3, 0), check=False),
                     lambda: (imp.impute(np.repeat(q[:1], 5, 0), check=False),
                              imp.impute(np.repeat(q[:1], 7, 0), check=False)))
    assert later == [], later
    assert imp.impute(q[:1], check=False, draws=np.int64(3)).spread.shape == (1, 19)  # any integer type


def test_measure_batch_pads_its_last_chunk():
    from jaxbody.data.mesh_graph import closed_surface
    from jaxbody.measurements.definition import MeasurementDefinition
    from jaxbody.measurements.measure import measure_batch

    v, f = cylinder()
    d = MeasurementDefinition(
        point_vertices=jnp.asarray(np.repeat(np.arange(64)[:, None], 3, 1), jnp.int32),
        point_weights=jnp.asarray(np.tile([1.0, 0.0, 0.0], (64, 1)), jnp.float32),
        point_next=jnp.asarray((np.arange(64) + 1) % 64, jnp.int32),
        point_measurement=jnp.full(64, 3, jnp.int32), plane_basis=jnp.zeros((19, 2, 3)),
        volume_faces=jnp.asarray(closed_surface(f, len(v))), n_vertices=len(v),
        kinds=("volume", "vertical_extent") + ("closed",) * 17)
    bodies = np.repeat(v[None], 300, 0).astype(np.float32)
    a, b = twice(lambda: measure_batch(d, bodies[:129]), lambda: measure_batch(d, bodies[:300]))
    assert b == []  # 129 and 300 bodies: chunks of 128, the last one padded
    out = measure_batch(d, bodies[:3])
    assert out.shape == (3, 19) and np.allclose(out, out[0])


@pytest.mark.slow
def test_refine_and_rebuild_compile_once(mini_model):
    from jaxbody.evaluation.experiments import rebuild
    from jaxbody.online.refine import refine

    target = np.asarray(mini_model.test_measurements[0])
    a, b = twice(lambda: refine(mini_model, target, feature_damping=0.05, max_steps=3, throw=False),
                 lambda: refine(mini_model, target + 1.0, feature_damping=0.2, residual_damping=0.7, max_steps=3,
                                throw=False))
    assert any("_solve" in n for n in a) and b == []
    m = np.asarray(mini_model.train_measurements)
    a, b = twice(lambda: rebuild(mini_model, m[:30], "rfe"), lambda: rebuild(mini_model, m[:17], "rfe"))
    assert b == []


@pytest.mark.slow
def test_exact_mode_compiles_once_across_batch_sizes(mini_model):
    """Batches of 3, 5 and 7 requests share one padded shape (8): once one has compiled, the others compile
    nothing."""
    from jaxbody.online.exact import exact_vertices, padded_size

    assert padded_size(3) == padded_size(5) == padded_size(7) == 8 and padded_size(1) == 1

    rows = np.asarray(mini_model.test_measurements, np.float32)
    meet = np.zeros((8, 19), bool)
    meet[:, :2] = True  # height and weight given, the rest free
    batch = np.repeat(rows[:1], 8, 0) + np.arange(8)[:, None].astype(np.float32)
    exact_vertices(mini_model, batch[:3], meet=meet[:3], throw=False)  # compiles, unless an earlier test did
    with compilations() as later:
        exact_vertices(mini_model, batch[:5], meet=meet[:5], throw=False)
        exact_vertices(mini_model, batch[:7], meet=meet[:7], throw=False)
    assert later == [], later


@pytest.mark.slow
def test_fit_scan_compiles_nothing_new_for_a_scan_of_another_size(mini_model):
    """Two scans of different point counts: the second fit reuses the first one's compiled solves."""
    from jaxbody.inverse.fit import fit_scan

    faces = np.asarray(mini_model.faces)
    v = np.asarray(mini_model.template, np.float64)
    rng = np.random.default_rng(0)
    from jaxbody.inverse.scan import surface_points

    a = surface_points(v, faces, 2300, rng)
    b = surface_points(v, faces, 2100, rng) + [0.3, -0.2, 0.0]
    _, second = twice(lambda: fit_scan(mini_model, a, rounds=6, throw=False, conform_surface=False),
                      lambda: fit_scan(mini_model, b, rounds=6, throw=False, conform_surface=False))
    assert second == [], second
