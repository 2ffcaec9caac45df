"""The app's body for the values on the page: the method's body, or exact mode's when values are held."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from jaxbody.measurements.measure import measure
from jaxbody.online.exact import exact_vertices
from jaxbody.online.maps import features_of, reshape_vertices

__all__ = ["render_values", "shown", "has_skeleton", "extended_sheet"]


@eqx.filter_jit
def _render(model, values, method):
    """Vertices and their 19 measurements, one compiled call (the slider path)."""
    v = reshape_vertices(model, features_of(model, values), method)
    return v, measure(model.definition, v)


def has_skeleton(vertices) -> bool:
    """Whether the body is on Anny's topology, the one with a skeleton to pose."""
    from jaxbody.data.rig import load_rig

    return np.shape(vertices) == (load_rig().n_vertices, 3)


def shown(vertices, pose: str):
    """The body as the page shows it: in ``pose`` where it has Anny's skeleton, else as it is."""
    from jaxbody.data.rig import load_rig
    from jaxbody.deformation.named_poses import posed

    if pose == "a" or not has_skeleton(vertices):
        return np.asarray(vertices, np.float32)
    return np.asarray(posed(load_rig(), vertices, pose), np.float32)


def extended_sheet(vertices) -> dict[str, float]:
    """The body's extended sheet, {name: mm}."""
    from jaxbody.measurements.sheet import EXTENDED_NAMES, measure_extended

    return dict(zip(EXTENDED_NAMES, np.asarray(measure_extended(vertices)).tolist()))


def render_values(model, method, values, meet=None):
    """(vertices (V, 3) metres, measured (19,) mm and kg, worst miss of the met values in units of 1 mm / 0.1 kg
    or None): exact mode's body when ``meet`` holds any value, else the method's."""
    if meet is not None and meet.any():
        r = exact_vertices(model, np.asarray(values, np.float32), method, meet=meet, throw=False)
        return np.asarray(r.vertices), np.asarray(r.measured), float(r.residual)
    v, m = _render(model, jnp.asarray(values, jnp.float32), method)
    return np.asarray(v), np.asarray(m), None
