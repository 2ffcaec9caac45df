"""Training bodies that measure their people: a smooth correction on top of Anny's closest body.

Anny's closest body to a real person (:mod:`jaxbody.data.calibration`) misses
that person's 19 values by 8.6 mm (women) and 13.0 mm (men) on average: Anny's
shapes stop short of some people (a real man's rise 5 cm longer than any Anny
body of his height and hips). Maps trained on those bodies learn Anny's
measurement vectors, not real people's, and answer a real man's 19 values
with a body 3 cm short of the height he gave.

Each body is therefore moved by a smooth displacement in the span of the
local fields (:func:`jaxbody.training.local_fields.local_fields`: each
measurement's gradient diffused over a band around its path, the height a
vertical stretch) at two reaches, REACHES: the narrow ones keep a change near
its path, the broad ones give near-tied measurements (the back's neck to
gluteal hip and the rise share the lower back) independent ways to move.
They are built once on a fixed reference body (Anny's mean adult of that
sex, :func:`correction_fields`), so the same amplitudes give the same body on
every machine. Gauss-Newton on the amplitudes (minimum-norm steps, at most
MAX_STEP units a step), the Jacobian taken by forward-mode differentiation of
the measurement itself, until each body measures its person within
CORRECTION_TOLERANCE (1 mm, 0.1 kg). The fields being smooth bands, the
correction adds no crease (``benchmarks/body_checks.py`` scores the
corrected population against Anny's own).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Float

from jaxbody.data.mesh_graph import place_on_floor
from jaxbody.measurements.definition import MeasurementDefinition
from jaxbody.measurements.measure import measure
from jaxbody.training.local_fields import FIELD_UNITS, local_fields

__all__ = ["correction_fields", "solve_corrections", "apply_corrections", "CORRECTION_STEPS", "CORRECTION_TOLERANCE",
           "REACHES"]

REACHES = (0.03, 0.1)  # metres: the fields' diffusion lengths (a band around the path; about a body part)
CORRECTION_STEPS = 16  # Gauss-Newton steps (the measurements are near-linear in the fields: 3-4 usually do)
MAX_STEP = 30.0  # FIELD_UNITS: the most any field moves in one step (near-tied fields can ask for large, wrong ones)
CORRECTION_TOLERANCE = 1.0  # in FIELD_UNITS (1 mm, 0.1 kg): how closely a corrected body measures its person
_BATCH = 32  # bodies per compiled call
_DAMPING = 1e-6  # on J J^T (units^2): a measurement its field barely moves does not blow a step up


def correction_fields(sex: str, definition: MeasurementDefinition) -> np.ndarray:
    """(19 * len(REACHES), V, 3) float32 metres: the fields a correction is made of, built on Anny's mean adult of
    that sex (``jaxbody.data.synth.mean_body``), so they are the same wherever the population is rebuilt."""
    from jaxbody.data.synth import anny_faces, mean_body  # builds Anny: only when a population is built

    reference, faces = mean_body(sex), np.asarray(anny_faces())
    return np.concatenate([local_fields(reference, faces, definition, reach=r) for r in REACHES])


def apply_corrections(vertices: Float[np.ndarray, "N V 3"], fields: Float[np.ndarray, "K V 3"],
                      amplitudes: Float[np.ndarray, "N K"]) -> np.ndarray:
    """(N, V, 3) float32 metres: the bodies moved by their correction, on the floor.

    ``fields`` (K, V, 3) as :func:`correction_fields`; ``amplitudes`` (N, K) in FIELD_UNITS, as
    :func:`solve_corrections` returns them.
    """
    vertices, fields, amplitudes = np.asarray(vertices), np.asarray(fields), np.asarray(amplitudes)
    if vertices.ndim != 3 or fields.shape[1:] != vertices.shape[1:] or amplitudes.shape != (len(vertices),
                                                                                              len(fields)):
        raise ValueError(f"expected vertices (N, V, 3), fields (K, V, 3) and amplitudes (N, K) of one N, V and K; "
                         f"got {vertices.shape}, {fields.shape} and {amplitudes.shape}")
    moved = vertices + np.einsum("nk,kvd->nvd", amplitudes.astype(np.float32), fields.astype(np.float32))
    return np.asarray(place_on_floor(moved), np.float32)


@eqx.filter_jit
def _solve_block(definition, fields, vertices, targets):
    units = jnp.asarray(FIELD_UNITS, jnp.float32)

    def one(v, target):
        def measured(a):
            return measure(definition, v + jnp.tensordot(a, fields, axes=1))

        def with_value(a):
            m = measured(a)
            return m, m

        def step(a, _):
            jac, m = jax.jacfwd(with_value, has_aux=True)(a)  # the Jacobian and the value from one pass
            r = (target - m) / units
            j = jac / units[:, None]
            da = j.T @ jnp.linalg.solve(j @ j.T + _DAMPING * jnp.eye(len(r)), r)  # the minimum-norm step
            return a + da * jnp.minimum(1.0, MAX_STEP / jnp.maximum(jnp.max(jnp.abs(da)), 1e-12)), None

        a, _ = jax.lax.scan(step, jnp.zeros(len(fields), jnp.float32), None, length=CORRECTION_STEPS)
        return a, jnp.max(jnp.abs((measured(a) - target) / units))

    return jax.vmap(one)(vertices, targets)


def solve_corrections(definition: MeasurementDefinition, vertices: Float[np.ndarray, "N V 3"],
                      fields: Float[np.ndarray, "K V 3"], targets: Float[np.ndarray, "N 19"],
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Each body's correction toward its target measurements.

    Args:
        definition: the topology's measurement definition.
        vertices: (N, V, 3) metres, the bodies to correct.
        fields: (K, V, 3) the fields (metres per FIELD_UNITS) the correction is made of (:func:`correction_fields`).
        targets: (N, 19) what each body should measure (mm, kg).

    Returns:
        ``(amplitudes (N, K) float32 in FIELD_UNITS, residual (N,))``, the residual the
        largest |measured - target| of the corrected body in FIELD_UNITS (compare
        with CORRECTION_TOLERANCE: reported, never assumed).
    """
    vertices, targets = np.asarray(vertices, np.float32), np.asarray(targets, np.float32)
    if vertices.ndim != 3 or targets.shape != (len(vertices), len(definition.kinds)):
        raise ValueError(f"expected vertices (N, V, 3) and targets (N, 19); got {vertices.shape} and {targets.shape}")
    if not np.isfinite(targets).all():
        raise ValueError("targets must be finite")
    f = jnp.asarray(fields, jnp.float32)
    amplitudes = np.empty((len(targets), len(f)), np.float32)
    residual = np.empty(len(vertices), np.float32)
    for i in range(0, len(vertices), _BATCH):
        block, goal = vertices[i:i + _BATCH], targets[i:i + _BATCH]
        n = len(block)
        if n < _BATCH:  # one compiled shape for every block
            block = np.concatenate([block, np.repeat(block[-1:], _BATCH - n, axis=0)])
            goal = np.concatenate([goal, np.repeat(goal[-1:], _BATCH - n, axis=0)])
        a, r = _solve_block(definition, f, jnp.asarray(block), jnp.asarray(goal))
        amplitudes[i:i + n], residual[i:i + n] = np.asarray(a)[:n], np.asarray(r)[:n]
    return amplitudes, residual

