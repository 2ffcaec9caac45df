"""The app's body for the values on the page: the method's body, or exact mode's when values are held."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from jaxbody.measurements.measure import measure
from jaxbody.online.exact import exact_vertices
from jaxbody.online.maps import features_of, reshape_vertices

__all__ = ["render_values"]


@eqx.filter_jit
def _render(model, values, method):
    """Vertices and their 19 measurements, one compiled call (the slider path)."""
    v = reshape_vertices(model, features_of(model, values), method)
    return v, measure(model.definition, v)


def render_values(model, method, values, meet=None):
    """(vertices (V, 3) metres, measured (19,) mm and kg, worst miss of the met values in units of 1 mm / 0.1 kg
    or None): exact mode's body when ``meet`` holds any value, else the method's."""
    if meet is not None and meet.any():
        r = exact_vertices(model, np.asarray(values, np.float32), method, meet=meet, throw=False)
        return np.asarray(r.vertices), np.asarray(r.measured), float(r.residual)
    v, m = _render(model, jnp.asarray(values, jnp.float32), method)
    return np.asarray(v), np.asarray(m), None
