"""A trained method's maps: the per-facet affine maps and the collapsed vertex basis, and the method names.

Every method (RFE-local, SPRING, global) is affine in the 19 standardized
features x: per facet Q(x) = Q0 + x W, and, because the vertex solve is
linear, the vertices too,

    vertices = template + B [x; 1]       (B: (V, 3, D + 1), the collapsed basis)

:class:`MethodMaps` holds one method's W, Q0 and B, and the basis laid out for
one matrix product (what :mod:`jaxbody.online.maps` evaluates). It is part of
the model artifact: :mod:`jaxbody.training` makes it, the online stage reads it.
"""

from __future__ import annotations

import equinox as eqx
import numpy as np
from jaxtyping import Array, Float

from jaxbody.model.methods import DEFAULT_METHOD, METHOD_LABELS, METHODS, PAPER_METHODS
from jaxbody.precision import device_array

__all__ = ["MethodMaps", "METHODS", "PAPER_METHODS", "METHOD_LABELS", "DEFAULT_METHOD", "check_method"]

class MethodMaps(eqx.Module):
    """One method's per-facet affine maps and its collapsed basis.

    ``linear`` and ``offset`` are the basis laid out for one matrix product,
    vertices.ravel() = x @ linear + offset, the template folded into the offset;
    ``*_by_axis`` are the same with the x, y, z coordinates in three contiguous
    blocks, where the bounding box (floor placement) is a fast contiguous
    reduction. All are derived from ``basis`` and the template, not stored.
    """

    w: Float[Array, "F D 9"] | None  # None in a compact model (jaxbody.model.compact): no reference path
    q0: Float[Array, "F 9"] | None
    basis: Float[Array, "V 3 D+1"]  # displacement from the template per feature, and the constant
    linear: Float[Array, "D 3*V"]
    offset: Float[Array, " 3*V"]
    linear_by_axis: Float[Array, "D 3*V"]  # coordinate-major
    offset_by_axis: Float[Array, " 3*V"]

    @staticmethod
    def of(w, q0, basis, template) -> "MethodMaps":
        # Laid out on the host and sent once: op-by-op JAX here would compile a dozen small programs a load.
        basis = np.asarray(basis, np.float32)
        full = np.transpose(basis, (2, 0, 1)).copy()  # (D + 1, V, 3)
        full[-1] += np.asarray(template, np.float32)
        flat = full.reshape(full.shape[0], -1)
        by_axis = np.transpose(full, (0, 2, 1)).reshape(full.shape[0], -1)
        w, q0 = (None if a is None else device_array(a, np.float32) for a in (w, q0))
        return MethodMaps(w, q0, device_array(basis), device_array(flat[:-1]), device_array(flat[-1]),
                          device_array(by_axis[:-1]), device_array(by_axis[-1]))


def check_method(methods: dict, method: str) -> None:
    """Refuse a method name the model does not have."""
    if method not in METHODS or method not in methods:
        raise ValueError(f"method must be one of {tuple(m for m in METHODS if m in methods)}, got {method!r}")
