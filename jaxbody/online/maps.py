"""A trained method as a function: features in, deformations or vertices out.

Every method (RFE-local, SPRING, global) is affine in the 19 standardized
features x: per facet Q(x) = Q0 + x W, and, because the vertex solve is
linear, the vertices too,

    vertices = template + B [x; 1]       (B: (V, 3, D + 1), the collapsed basis)

:class:`MethodMaps` holds one method's W, Q0 and B, and the basis laid out for
one matrix product; :func:`reshape_vertices` is the jit-compiled core of every
online path. The functions here take the model's fields and never the model
type, so the model container (:mod:`jaxbody.online.body_model`) can offer them
as methods.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from jaxbody.data.mesh_graph import floor_shift
from jaxbody.measurements.features import standardize, transform

__all__ = ["MethodMaps", "METHODS", "PAPER_METHODS", "METHOD_LABELS", "DEFAULT_METHOD", "check_method", "features_of",
           "reshape_vertices", "collapsed_vertices", "apply_facet_maps"]

#: local_all: ours, the per-facet maps on all 19 measurements (no selection), the default (docs/selector.md
#: says why); rfe: the paper's RFE-local; spring and global: the baselines as the release builds them;
#: global_raw: ours, the global PCA of the unstandardized deformation entries.
METHODS = ("local_all", "rfe", "spring", "global", "global_raw")
PAPER_METHODS = ("rfe", "spring", "global")
DEFAULT_METHOD = "local_all"
METHOD_LABELS = {"local_all": "local, all 19 (ours)", "rfe": "RFE-local", "spring": "SPRING", "global": "global",
                 "global_raw": "global, raw PCA (ours)"}


class MethodMaps(eqx.Module):
    """One method's per-facet affine maps and its collapsed basis.

    ``linear`` and ``offset`` are the basis laid out for one matrix product,
    vertices.ravel() = x @ linear + offset, the template folded into the offset;
    ``*_by_axis`` are the same with the x, y, z coordinates in three contiguous
    blocks, where the bounding box (floor placement) is a fast contiguous
    reduction. All are derived from ``basis`` and the template, not stored.
    """

    w: Float[Array, "F D 9"]
    q0: Float[Array, "F 9"]
    basis: Float[Array, "V 3 D+1"]  # displacement from the template per feature, and the constant
    linear: Float[Array, "D 3V"]
    offset: Float[Array, " 3V"]
    linear_by_axis: Float[Array, "D 3V"]  # coordinate-major
    offset_by_axis: Float[Array, " 3V"]

    @staticmethod
    def of(w, q0, basis, template) -> "MethodMaps":
        basis = jnp.asarray(basis, jnp.float32)
        full = jnp.transpose(basis, (2, 0, 1)).at[-1].add(jnp.asarray(template, basis.dtype))  # (D + 1, V, 3)
        flat = full.reshape(full.shape[0], -1)
        by_axis = jnp.transpose(full, (0, 2, 1)).reshape(full.shape[0], -1)
        return MethodMaps(jnp.asarray(w, jnp.float32), jnp.asarray(q0, jnp.float32), basis, flat[:-1], flat[-1],
                          by_axis[:-1], by_axis[-1])


def check_method(methods: dict, method: str) -> None:
    """Refuse a method name the model does not have."""
    if method not in METHODS or method not in methods:
        raise ValueError(f"method must be one of {tuple(m for m in METHODS if m in methods)}, got {method!r}")


def features_of(model, measurements: Float[Array, "*B 19"]) -> Float[Array, "*B 19"]:
    """Standardized features (float32) of measurements (mm, kg), with the model's feature statistics."""
    return standardize(transform(measurements), model.feature_mean, model.feature_std)


@eqx.filter_jit
def reshape_vertices(model, x: Float[Array, "*B 19"], method: str = DEFAULT_METHOD) -> Float[Array, "*B V 3"]:
    """Vertices (metres) from standardized features via the collapsed basis, feet on the floor."""
    check_method(model.methods, method)
    return collapsed_vertices(model.methods[method], x)


def collapsed_vertices(maps: MethodMaps, x: Float[Array, "*B 19"]) -> Float[Array, "*B V 3"]:
    """:func:`reshape_vertices` given the method's maps alone (a small PyTree, cheap to pass to a jit)."""
    n = maps.basis.shape[0]
    # One (B, D) x (D, 3V) product gives the vertices (the template sits in the
    # offset); a second, coordinate-major one gives the bounding box by
    # contiguous reductions, far cheaper on CPU than reducing the (V, 3) layout.
    v = (x @ maps.linear + maps.offset).reshape(x.shape[:-1] + (n, 3))
    by_axis = (x @ maps.linear_by_axis + maps.offset_by_axis).reshape(x.shape[:-1] + (3, n))
    shift = floor_shift(by_axis.min(axis=-1), by_axis.max(axis=-1))
    return v - shift[..., None, :]


def apply_facet_maps(w: Float[Array, "F D 9"], q0: Float[Array, "F 9"], x: Float[Array, " D"]) -> Float[Array, "F 3 3"]:
    """Q (F, 3, 3) of one standardized feature vector x (D,)."""
    return (q0 + jnp.einsum("d,fdk->fk", x, w)).reshape(-1, 3, 3)
