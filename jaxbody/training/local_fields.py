"""Each measurement's local field: a smooth displacement of the body that moves that one measurement.

A trained body space (the method's 19 feature directions and the population's
residual modes) cannot reach every real person's 19 values (a real man's
height 3 cm off, his hip 4 cm): the training bodies are Anny's, and Anny's
shapes stop short of some people. Exact mode (:mod:`jaxbody.online.exact`)
closes what is left with these fields, one per measurement, after the body
space has done what it can, so that the answer stays the plain body where
that body is already right.

Field i is measurement i's gradient on the template (the path's outward and
along-path pulls, the volume's normals) smoothed by implicit diffusion over
the mesh, (I + REACH^2 L)^-2 (L the mesh graph's Laplacian with edges weighted
by 1 / length^2, so REACH is a length in metres: a field spreads over a band a
few centimetres wide around its path instead of moving single vertices, and
fades beyond), scaled so that one unit
of it moves its own measurement by one unit of the exact-mode residual (1 mm,
0.1 kg). The height's field is a vertical stretch from the floor (moving the
crown alone would make a cone of the head).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from jaxtyping import Float, Int
from scipy.sparse.linalg import splu

from jaxbody.data.mesh_graph import edges, laplacian
from jaxbody.measurements.definition import MeasurementDefinition
from jaxbody.measurements.measure import measure
from jaxbody.measurements.names import MEASUREMENT_NAMES

__all__ = ["local_fields", "REACH", "FIELD_UNITS"]

REACH = 0.03  # metres: a field decays over about this far from its path (the diffusion's length, per pass)
FIELD_UNITS = np.array([0.1] + [1.0] * (len(MEASUREMENT_NAMES) - 1))  # kg, then mm: one unit of a field
_HEIGHT = MEASUREMENT_NAMES.index("height")


def local_fields(template: Float[np.ndarray, "V 3"], faces: Int[np.ndarray, "F 3"],
                 definition: MeasurementDefinition, *, reach: float = REACH) -> np.ndarray:
    """(19, V, 3) float32 metres: field i moves measurement i by one FIELD_UNITS on the template.

    ``reach`` (metres) is the diffusion's length: how far from its path a field spreads.

    Raises:
        ValueError: a measurement the template's own geometry cannot move (a zero gradient).
    """
    v = np.asarray(template, np.float64)
    n = len(v)
    grads = np.asarray(jax.jacrev(lambda x: measure(definition, x))(jnp.asarray(v, jnp.float32)), np.float64)
    e = edges(np.asarray(faces), n)
    # Edges weighted by 1 / length^2, so the diffusion's length is metres whatever the triangles' sizes (Anny's
    # legs have long thin ones: hop counts would reach three times as far there as on the face).
    inverse_square = 1.0 / np.maximum(np.sum((v[e[:, 0]] - v[e[:, 1]]) ** 2, axis=1), 1e-12)
    system = (sp.identity(n) + reach**2 * laplacian(np.asarray(faces), n, inverse_square)).tocsc()
    lu = splu(system)
    flat = grads.transpose(1, 0, 2).reshape(n, -1)  # (V, 19 * 3): every field's coordinates as columns
    smooth = lu.solve(lu.solve(flat)).reshape(n, len(grads), 3).transpose(1, 0, 2)
    z = v[:, 2] - v[:, 2].min()
    smooth[_HEIGHT] = np.column_stack([np.zeros(n), np.zeros(n), z / z.max()])
    effect = np.einsum("ivd,ivd->i", grads, smooth)  # each field's first-order change of its own measurement
    if np.any(np.abs(effect) < 1e-9):
        bad = [MEASUREMENT_NAMES[i] for i in np.nonzero(np.abs(effect) < 1e-9)[0]]
        raise ValueError(f"the template's geometry does not move {bad}: check the measurement definition")
    return (smooth * (FIELD_UNITS / effect)[:, None, None]).astype(np.float32)
