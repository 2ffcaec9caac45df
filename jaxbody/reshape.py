"""Reshape: from measurements to a body mesh, jit-compiled end to end.

``reshape_vertices(model, x, method)`` is the pure core: standardized features
in, vertices out, through the collapsed basis (one small matrix product). The
reference path goes through the per-facet maps and the CG vertex solve.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxbody.features import standardize, transform
from jaxbody.mapping import apply_facet_maps
from jaxbody.measure import MEASUREMENT_NAMES, measure
from jaxbody.model import METHODS, BodyModel
from jaxbody.solve import make_solver, vertices_from_deformations
from jaxbody.units import check_plausible

__all__ = ["Body", "features_of", "reshape", "reshape_vertices", "reshape_vertices_reference"]


def features_of(model: BodyModel, measurements: Float[Array, "*B 19"]) -> Float[Array, "*B 19"]:
    """Standardized features of measurements (mm, kg)."""
    return standardize(transform(jnp.asarray(measurements, jnp.float32)), model.feature_mean, model.feature_std)


def _check_method(model, method):
    if method not in METHODS or method not in model.methods:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")


@eqx.filter_jit
def reshape_vertices(model: BodyModel, x: Float[Array, "*B 19"], method: str = "rfe") -> Float[Array, "*B V 3"]:
    """Vertices (metres) from standardized features via the collapsed basis, feet on the floor."""
    _check_method(model, method)
    mm = model.methods[method]
    n = model.template.shape[0]
    # One (B, D) x (D, 3V) product gives the vertices (the template sits in the
    # offset); a second, coordinate-major one gives the bounding box by
    # contiguous reductions, far cheaper on CPU than reducing the (V, 3) layout.
    v = (x @ mm.linear + mm.offset).reshape(x.shape[:-1] + (n, 3))
    by_axis = (x @ mm.linear_by_axis + mm.offset_by_axis).reshape(x.shape[:-1] + (3, n))
    lo, hi = by_axis.min(axis=-1), by_axis.max(axis=-1)
    shift = jnp.concatenate([(lo[..., :2] + hi[..., :2]) / 2, lo[..., 2:]], axis=-1)
    return v - shift[..., None, :]


def _on_floor(v):
    lo, hi = v.min(axis=-2, keepdims=True), v.max(axis=-2, keepdims=True)
    shift = jnp.concatenate([(lo[..., :2] + hi[..., :2]) / 2, lo[..., 2:]], axis=-1)
    return v - shift


def reshape_vertices_reference(model: BodyModel, x: Float[np.ndarray, "19"], method: str = "rfe",
                               *, float64: bool = True, solver=None) -> np.ndarray:
    """The same body through per-facet deformations and a CG solve (the reference path).

    solver: a prebuilt ``make_solver(model.template, model.faces)``, to reuse across calls.
    """
    _check_method(model, method)
    mm = model.methods[method]
    q = apply_facet_maps(mm.w, mm.q0, jnp.asarray(x, jnp.float32))
    if solver is None:
        solver = make_solver(np.asarray(model.template), np.asarray(model.faces))
    v, res = vertices_from_deformations(solver, q, tol=1e-9 if float64 else 1e-6, float64=float64)
    return np.asarray(_on_floor(jnp.asarray(v, jnp.float32)))


@dataclasses.dataclass(frozen=True)
class Body:
    """A reshaped body (or a batch of them).

    vertices: (V, 3) or (B, V, 3) metres; faces: (F, 3);
    used: the 19 values the body was built from, after imputation (mm, kg);
    measured: the 19 values measured on the output mesh.
    """

    vertices: np.ndarray
    faces: np.ndarray
    used: dict
    measured: dict


def reshape(model: BodyModel, measurements: dict, method: str = "rfe", *, impute: bool = True,
            solver: str = "collapsed") -> Body:
    """Build a body from measurements (mm, kg).

    measurements: {name: value} for one person, or {name: array} of equal length
    for many (a batch). Missing measurements are imputed (impute=True) or must all
    be given (impute=False).
    """
    _check_method(model, method)
    if solver not in ("collapsed", "reference"):
        raise ValueError(f"solver must be 'collapsed' or 'reference', got {solver!r}")
    arrays = {k: np.atleast_1d(np.asarray(v, np.float64)) for k, v in measurements.items()}
    lengths = {len(a) for a in arrays.values()}
    if len(lengths) > 1:
        raise ValueError(f"batched measurements must have equal lengths, got {sorted(lengths)}")
    batch = not all(np.ndim(v) == 0 for v in measurements.values())
    check_plausible(arrays, model.imputer.mean, model.imputer.std)
    n = lengths.pop() if lengths else 1
    rows = np.full((n, 19), np.nan)
    for k, a in arrays.items():
        rows[:, MEASUREMENT_NAMES.index(k)] = a
    if np.isnan(rows).any():
        if not impute:
            missing = [MEASUREMENT_NAMES[i] for i in np.nonzero(np.isnan(rows).any(0))[0]]
            raise ValueError(f"impute=False needs all 19 measurements; missing {missing}")
        rows = model.imputer.impute(rows)
    x = features_of(model, jnp.asarray(rows, jnp.float32))
    if solver == "collapsed":
        verts = np.asarray(reshape_vertices(model, x, method))
    else:
        ref_solver = make_solver(np.asarray(model.template), np.asarray(model.faces))
        verts = np.stack([reshape_vertices_reference(model, np.asarray(xi), method, solver=ref_solver) for xi in x])
    measured = np.asarray(_measure_batch(model.definition, jnp.asarray(verts)))
    pack = (lambda a: {k: a[:, i] for i, k in enumerate(MEASUREMENT_NAMES)}) if batch else (
        lambda a: {k: float(a[0, i]) for i, k in enumerate(MEASUREMENT_NAMES)})
    return Body(vertices=verts if batch else verts[0], faces=np.asarray(model.faces), used=pack(rows),
                measured=pack(measured))


@eqx.filter_jit
def _measure_batch(definition, verts):
    import jax

    return jax.vmap(lambda v: measure(definition, v))(verts)
