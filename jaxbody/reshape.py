"""Reshape: from measurements to a body mesh, jit-compiled end to end.

``reshape_vertices(model, x, method)`` is the pure core: standardized features
in, vertices out, through the collapsed basis (one small matrix product). The
reference path goes through the per-facet maps and the CG vertex solve.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxbody.features import standardize, transform
from jaxbody.mapping import apply_facet_maps
from jaxbody.model import METHODS, BodyModel
from jaxbody.solve import make_solver, vertices_from_deformations

__all__ = ["features_of", "reshape_vertices", "reshape_vertices_reference"]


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
    basis = model.methods[method].basis  # (V, 3, D + 1)
    xe = jnp.concatenate([x, jnp.ones(x.shape[:-1] + (1,), x.dtype)], axis=-1)
    v = model.template + jnp.einsum("vcd,...d->...vc", basis, xe)
    return _on_floor(v)


def _on_floor(v):
    lo, hi = v.min(axis=-2, keepdims=True), v.max(axis=-2, keepdims=True)
    shift = jnp.concatenate([(lo[..., :2] + hi[..., :2]) / 2, lo[..., 2:]], axis=-1)
    return v - shift


def reshape_vertices_reference(model: BodyModel, x: Float[np.ndarray, "19"], method: str = "rfe",
                               *, float64: bool = True) -> np.ndarray:
    """The same body through per-facet deformations and a CG solve (the reference path)."""
    _check_method(model, method)
    mm = model.methods[method]
    q = apply_facet_maps(mm.w, mm.q0, jnp.asarray(x, jnp.float32))
    solver = make_solver(np.asarray(model.template), np.asarray(model.faces))
    v, res = vertices_from_deformations(solver, q, tol=1e-9 if float64 else 1e-6, float64=float64)
    return np.asarray(_on_floor(jnp.asarray(v, jnp.float32)))
