"""A trained method as a function: features in, deformations or vertices out.

A method's maps (:class:`~jaxbody.model.maps.MethodMaps`, part of the model
artifact) are affine in the 19 standardized features; :func:`reshape_vertices`
is the jit-compiled core of every online path, one matrix product.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from jaxbody.data.mesh_graph import floor_shift
from jaxbody.measurements.features import standardize, transform
from jaxbody.model.maps import DEFAULT_METHOD, MethodMaps, check_method

__all__ = ["features_of", "reshape_vertices", "collapsed_vertices", "apply_facet_maps"]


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
