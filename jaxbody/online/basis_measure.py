"""The 19 measurements of a collapsed body straight from its features, without building the mesh.

A method's :class:`~jaxbody.model.measure_basis.MeasureBasis` (built with the
model) gives every path point, the vertices' heights and the enclosed volume
as polynomials in x~ = [x, 1]; a batch's measurements cost a few small
products per body instead of gathering and summing the whole mesh: what lets
``model.reshape`` return the measured values of 10 000 bodies at the speed of
the core. The floor placement is a translation, which none of the 19 sees.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from jaxbody.measurements.names import N_MEASUREMENTS
from jaxbody.model.measure_basis import MeasureBasis

__all__ = ["measure_features"]


@jax.jit
def measure_features(basis: MeasureBasis, x: Float[Array, "B 19"]) -> Float[Array, "B 19"]:
    """(B, 19) measurements (mm, kg) of the bodies of standardized features x (B, 19)."""
    xt = jnp.concatenate([x, jnp.ones(x.shape[:-1] + (1,), x.dtype)], axis=-1)
    points = jnp.einsum("bi,ipd->bpd", xt, basis.points)
    seg = jnp.linalg.norm(points[:, basis.point_next] - points, axis=-1)  # (B, P)
    owner = jax.nn.one_hot(basis.point_measurement, N_MEASUREMENTS, dtype=seg.dtype)
    lengths = seg @ owner  # (B, 19) metres, summed per path by a product rather than a scatter
    z = xt @ basis.heights
    extent = z.max(-1) - z.min(-1)
    volume = jnp.abs(jnp.einsum("ijk,bi,bj,bk->b", basis.volume, xt, xt, xt))
    out = []
    for i, kind in enumerate(basis.kinds):
        out.append({"open": lengths[:, i] * 1000.0, "closed": lengths[:, i] * 1000.0,
                    "vertical_extent": extent * 1000.0, "volume": volume * basis.density}[kind])
    return jnp.stack(out, axis=-1)
