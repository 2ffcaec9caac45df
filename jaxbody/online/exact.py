"""Exact mode: the body whose own tape measurements are the ones requested.

A method's body for a request is a least-squares answer: its maps were fitted
over the population, so the mesh misses its own inputs by millimetres (RFE-
local's chest by about a centimetre). Exact mode moves the body within the
model's body space,

    v(x, z) = reshape_vertices(x) + z @ residual_modes,

(x the 19 standardized features, z the K population residual modes, each one
population std, so z ~ N(0, I) is the population prior) to the nearest body,
in those whitened coordinates, whose measurements equal the request:

    min ||x - x0||^2 + ||z||^2   subject to   measure(v(x, z)) = target,

x0 the request's own features (the body space's prior is N(0, I) in these
coordinates, so this asks for the most probable body that measures the request;
the minimum-norm steps below, from x0, land on or near it).
Gauss-Newton on the constraints: a step linearizes the 19 measurements about
the current body and takes the minimum-norm step that meets them. The
Jacobian comes from the parts of the measurement (path tangents, the volume's
gradient, the height's top and bottom) against precomputed motions of the
path segments, not from pushing 19 + K full meshes through the measurement;
measurements are near-linear in the body, so one Jacobian serves a few chord
steps (SCHEDULE), and what those leave short is solved again with a fresh one
every step. The last residual is checked, never assumed (for a batch measured
in the lifted space, :mod:`jaxbody.model.space_measure`, on its lifted
measurements: the mesh's to within 0.01 mm and 0.002 kg; the height from the
built body itself).

With ``meet`` only some values are constraints (the ones a user gave); the
others follow the body, which moves as little as it can.

The solve is pure and jit-compiled, and batched by ``vmap``; it reports
failure one way, the largest miss in units of 1 mm and 0.1 kg
(:class:`ExactResult`), which :func:`exact_vertices` raises as
:class:`~jaxbody.errors.ConvergenceError` with ``throw=True``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxbody.data.mesh_graph import place_on_floor
from jaxbody.errors import ConvergenceError
from jaxbody.measurements.measure import measure
from jaxbody.measurements.names import MEASUREMENT_NAMES
from jaxbody.model.body_model import BodyModel
from jaxbody.model.exact_space import ExactSpace, height_jacobian, path_jacobian, segment_tangents
from jaxbody.model.maps import DEFAULT_METHOD, check_method
from jaxbody.model.space_measure import SpaceMeasure, check_lift, kept_lift, lifted_values, lifted_values_and_jacobian
from jaxbody.online.chunks import CHUNK, in_chunks, padded_size, replace_rows
from jaxbody.persistent_jit import persistent_jit

__all__ = ["ExactResult", "exact_vertices", "padded_size", "TOLERANCE", "UNITS", "CHUNK"]

UNITS = np.array([0.1] + [1.0] * (len(MEASUREMENT_NAMES) - 1), np.float32)  # kg, then mm: the residual's units
TOLERANCE = 0.5  # in UNITS: 0.5 mm and 0.05 kg
# Per step: a fresh Jacobian (True) or the last one again (a chord step: the measurements are near-linear in
# the body, so one Jacobian serves four steps for the population's requests). Requests it leaves short are
# solved again with a fresh Jacobian every step (FALLBACK).
SCHEDULE = (True, False, False, False)
FALLBACK = (True, True, True, True, True, True)
POLISH_STEPS = 12  # Gauss-Newton steps with the local fields, for what the body space leaves short (near-linear)
MAX_FIELD_STEP = 40.0  # units (mm, 0.1 kg): the most a local field moves in one of those steps
HEIGHT_SOFTNESS = 0.002  # metres
MAX_STEP = 3.0  # population std, the longest step
DAMPING = 1e-6  # on J J^T (units^2), so a measurement no direction reaches does not blow the step up
# From this many requests a call measures its bodies in the lifted space (jaxbody.model.space_measure: about six
# times faster a body; its lift is built once a machine, 0.3 s, then read: space_measure.kept_lift); fewer as meshes.
LIFT_FROM = 128


class ExactResult(eqx.Module):
    """Exact-mode bodies, one per request of the batch.

    vertices: (*B, V, 3) metres, feet on the floor; features, modes: where in
    the body space they lie; local: (*B, 19) how much of each measurement's
    local field was added where the body space fell short (in its units, 1 mm
    or 0.1 kg; zero where it did not); measured: (*B, 19) their own
    measurements (mm, kg); residual: (*B,) the largest |measured - target| in
    units of 1 mm and 0.1 kg (at most TOLERANCE when the request was reached).
    """

    vertices: Float[Array, "*B V 3"]
    features: Float[Array, "*B 19"]
    modes: Float[Array, "*B K"]
    local: Float[Array, "*B 19"]
    measured: Float[Array, "*B 19"]
    residual: Float[Array, "*B"]

    @property
    def reached(self) -> Array:
        return self.residual <= TOLERANCE


def _volume_gradient(faces, incident, vertices):
    """(V, 3) d signed volume / d vertices (m^2) of the closed surface ``faces``."""
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    bc = jnp.cross(b, c)
    per_corner = jnp.stack([bc, jnp.cross(c, a), jnp.cross(a, b)], 1).reshape(-1, 3) / 6.0
    per_corner = jnp.concatenate([per_corner, jnp.zeros((1, 3), per_corner.dtype)])  # the padding's row
    return per_corner[incident].sum(1)


def _jacobian(definition, vertices, directions, segment_index, segment_directions, incident, winding):
    """(19, U) d measurements / d u at ``vertices``, for v = v0 + u @ directions (mm and kg per unit of u).

    Built from the parts of :func:`measure` rather than by differentiating it
    along all U directions, which would push U full meshes through it: a path
    length moves with its segments' unit tangents along ``segment_directions``
    (each direction's motion of each measurement's segments, precomputed in
    blocks: :func:`~jaxbody.model.exact_space.path_blocks`), the volume with
    its gradient, the height with its top and bottom vertices.
    """
    from jaxbody.measurements.measure import by_kind, path_points

    tangent = segment_tangents(definition, path_points(definition, vertices))
    d_len = path_jacobian(segment_index, segment_directions, tangent)  # (19, U) metres per unit
    grad_vol = _volume_gradient(definition.volume_faces, incident, vertices)
    d_weight = jnp.tensordot(directions, grad_vol, axes=([1, 2], [0, 1])) * (definition.density * winding)
    d_height = height_jacobian(vertices[:, 2], directions[:, :, 2], HEIGHT_SOFTNESS)
    return by_kind(definition, d_len * 1000.0, d_height * 1000.0, d_weight)


def _solve_one(space: ExactSpace, target, meet, schedule, lifted: SpaceMeasure | None = None):
    from jaxbody.measurements.features import standardize, transform

    units = jnp.asarray(UNITS)
    d = space.definition
    x0 = standardize(transform(target), space.feature_mean, space.feature_std)
    h = meet.astype(jnp.float32)
    free = jnp.diag(1.0 - h)  # rows not met: decoupled, their multipliers zero

    def coordinates(u):  # the body's coordinates w in the lifted space (w_0 = 1: the offset)
        return jnp.concatenate([jnp.ones(1, u.dtype), x0 + u[:19], u[19:]])

    def body(u):  # off the floor: every measurement is unchanged by a translation, so only the answer is placed
        offset = jnp.reshape(space.offset, space.directions.shape[1:])
        return offset + jnp.tensordot(coordinates(u)[1:], space.directions, axes=1)

    u = jnp.zeros(space.directions.shape[0], jnp.float32)
    best_u, best_m, best = u, target, jnp.inf
    for refresh in schedule + (None,):  # static: unrolled; the last round only measures
        if lifted is None:
            v = body(u)
            measured = measure(d, v)
            if refresh:
                jac = _jacobian(d, v, space.directions, space.segment_index, space.segment_directions,
                                space.incident, space.winding)
        elif refresh:  # the values and the Jacobian from the same lifted parts
            measured, jac = lifted_values_and_jacobian(lifted, space, coordinates(u), HEIGHT_SOFTNESS)
        else:
            measured = lifted_values(lifted, space, coordinates(u))
        r = (measured - target) / units * h
        worst = jnp.max(jnp.abs(r))
        better = worst < best
        best_u, best_m = jnp.where(better, u, best_u), jnp.where(better, measured, best_m)
        best = jnp.minimum(worst, best)
        if refresh is None:
            break
        if refresh:
            jac = jac / units[:, None] * h[:, None]
            # Cholesky of J J^T, kept for the chord steps that reuse this Jacobian.
            factor = jax.scipy.linalg.cho_factor(jac @ jac.T + free + DAMPING * jnp.eye(19, dtype=u.dtype))
        # The minimum-norm step meeting the linearized constraints r + J du = 0. (Steps, not the minimum-norm
        # u itself: that would put the Jacobian's error, stale in a chord step, on all of u.) A step is at most
        # MAX_STEP population std long, so an unreachable request stops near its nearest body, not far past it.
        du = jac.T @ jax.scipy.linalg.cho_solve(factor, r)
        u = u - du * jnp.minimum(1.0, MAX_STEP / jnp.maximum(jnp.linalg.norm(du), 1e-12))
    # The best body seen (the last one unless the request is out of reach), its measurements from its round.
    vertices = place_on_floor(body(best_u))
    if lifted is not None:  # the lift's height is over its candidate extremes: the built body's is the answer's
        extent = (jnp.max(vertices[:, 2]) - jnp.min(vertices[:, 2])) * 1000.0
        best_m = jnp.where(jnp.asarray([k == "vertical_extent" for k in d.kinds]), extent, best_m)
        best = jnp.max(jnp.abs((best_m - target) / units * h))
    return ExactResult(vertices, x0 + best_u[:19], best_u[19:], jnp.zeros(19, u.dtype), best_m, best)


def _polish_one(space: ExactSpace, start: ExactResult, target, meet):
    """What the body space left short, closed with the measurements' local fields (Gauss-Newton, minimum-norm
    in the fields' units, so each field moves as few millimetres as the request needs). A step that does not
    lower the largest miss is taken back and halved (the fields of paths that share vertices, such as the rise
    and the back length through the crotch and seat, are nearly tied, and a full step can overshoot)."""
    units = jnp.asarray(UNITS)
    d = space.definition
    h = meet.astype(jnp.float32)
    free = jnp.diag(1.0 - h)
    best_u = jnp.zeros(space.fields.shape[0], jnp.float32)
    best_m, best = start.measured, start.residual
    u, scale = best_u, jnp.float32(1.0)

    def body(u):
        return start.vertices + jnp.tensordot(u, space.fields, axes=1)

    for last in (False,) * POLISH_STEPS + (True,):
        measured = measure(d, body(u))
        worst = jnp.max(jnp.abs((measured - target) / units * h))
        better = worst < best
        best_u, best_m = jnp.where(better, u, best_u), jnp.where(better, measured, best_m)
        best = jnp.minimum(worst, best)
        if last:
            break
        scale = jnp.where(better, jnp.minimum(2.0 * scale, 1.0), 0.5 * scale)
        v = body(best_u)  # every step from the best body so far
        jac = _jacobian(d, v, space.fields, space.segment_index, space.field_segments, space.incident, space.winding)
        jac = jac / units[:, None] * h[:, None]
        r = (best_m - target) / units * h
        du = jac.T @ jnp.linalg.solve(jac @ jac.T + free + DAMPING * jnp.eye(19, dtype=best_u.dtype), r)
        # At most MAX_FIELD_STEP units of any field a step: near-tied fields can ask for large, wrong steps.
        u = best_u - scale * du * jnp.minimum(1.0, MAX_FIELD_STEP / jnp.maximum(jnp.max(jnp.abs(du)), 1e-12))
    return ExactResult(place_on_floor(body(best_u)), start.features, start.modes, best_u, best_m, best)


@persistent_jit
def _solve_fields(space, targets, meet, schedule, lifted):
    return tuple(jax.tree_util.tree_leaves(jax.vmap(lambda t, m: _solve_one(space, t, m, schedule, lifted))(targets,
                                                                                                          meet)))


@persistent_jit
def _polish_fields(space, start, targets, meet):
    return tuple(jax.tree_util.tree_leaves(jax.vmap(lambda s, t, m: _polish_one(space, s, t, m))(start, targets,
                                                                                                 meet)))


def _solve(space, targets, meet, schedule, lifted=None) -> ExactResult:
    return ExactResult(*_solve_fields(space, targets, meet, schedule, lifted))


def _polish(space, start, targets, meet) -> ExactResult:
    return ExactResult(*_polish_fields(space, start, targets, meet))


def exact_vertices(model: BodyModel, targets: Float[np.ndarray, "*B 19"], method: str = DEFAULT_METHOD, *,
                   meet: np.ndarray | None = None, schedule: tuple[bool, ...] = SCHEDULE, local: bool = True,
                   lifted: SpaceMeasure | None = None, throw: bool = True) -> ExactResult:
    """Exact-mode bodies for complete requests (19 values each, mm and kg; impute first).

    Args:
        targets: (*B, 19) the requests (mm, kg).
        meet: (*B, 19) bool, the values the body must measure (default: all
            19). The others are free: the body moves as little as it can, so
            they keep the method's answer for the request as nearly as the met
            ones allow (pass the given ones, and an imputed value follows the
            body). A few of the 19 are nearly tied to each other on the body
            (the two arm lengths and the back width), so a full set that
            breaks the tie cannot be met in the body space alone; the local
            fields then close it.
        local: where the body space falls short, add the measurements' local
            fields (:mod:`jaxbody.training.local_fields`: smooth displacements
            around each measurement's path) until the met values are met; the
            body space answers alone where it can, so a request it reaches keeps
            its body. With False, only the body space (the earlier exact mode).
        lifted: the method's space lifted to its coordinates
            (:func:`jaxbody.model.space_measure.lift` of
            ``model.exact_spaces[method]``): the bodies are measured in it,
            not as meshes. By default a call of LIFT_FROM requests or more
            uses the space's :func:`~jaxbody.model.space_measure.kept_lift`
            (built once a machine, about 0.3 s, stored in the cache and read
            by later calls); fewer are measured as meshes unless a lift
            is passed.

    Raises:
        ConvergenceError: (with throw=True) a request the body space could not
            reach to TOLERANCE; the message names the request's worst
            measurements, what was asked and what the nearest body measures.
            With throw=False the result's ``residual`` says so instead.
    """
    check_method(model.methods, method)
    t = np.asarray(targets, np.float32)
    if t.shape[-1:] != (19,) or not np.all(np.isfinite(t)) or t.size == 0:
        raise ValueError(f"targets must be finite, of shape (..., 19) with at least one request, got shape {t.shape}")
    lead = t.shape[:-1]
    mask = np.ones(t.shape, bool) if meet is None else np.asarray(meet)
    if mask.dtype != bool or mask.shape != t.shape:
        raise ValueError(f"meet must be a bool mask of the targets' shape {t.shape}, got {mask.dtype} {mask.shape}")
    space = model.exact_spaces[method]
    flat_t, flat_m = t.reshape(-1, 19), mask.reshape(-1, 19)
    schedule = tuple(bool(b) for b in schedule)
    targets, meets = flat_t, flat_m
    if lifted is None and len(targets) >= LIFT_FROM:
        lifted = kept_lift(space)
    elif lifted is not None:
        check_lift(lifted, space, method)
    out = in_chunks(lambda t, m: _solve(space, t, m, schedule, lifted), targets, meets)
    short = np.nonzero(out.residual > TOLERANCE)[0]
    if len(short) and schedule == SCHEDULE:
        out = replace_rows(out, short, in_chunks(lambda t, m: _solve(space, t, m, FALLBACK, lifted), targets[short],
                                              meets[short]))
    short = np.nonzero(out.residual > TOLERANCE)[0]
    if len(short) and local:
        # What the body space cannot reach: the measurements' local fields close it, from the method's own body
        # (not from the body space's nearest miss, which for real people had gone far along the residual modes
        # and folded: 18 of 100 real women over the crease limit, against none from the plain body; the
        # choice and its figures are in docs/exact_real_people.md).
        plain = in_chunks(lambda t, m: _solve(space, t, m, (), lifted), targets[short], meets[short])
        out = replace_rows(out, short, in_chunks(lambda s, t, m: _polish(space, s, t, m), plain, targets[short],
                                              meets[short]))
    out = jax.tree_util.tree_map(lambda a: a.reshape(lead + a.shape[1:]), out)
    residual = np.asarray(out.residual).reshape(-1)
    if throw and residual.size and residual.max() > TOLERANCE:
        worst = int(residual.argmax())
        asked, got = t.reshape(-1, 19)[worst], np.asarray(out.measured).reshape(-1, 19)[worst]
        miss = np.where(mask.reshape(-1, 19)[worst], np.abs(got - asked) / UNITS, 0.0)
        order = [i for i in np.argsort(-miss) if miss[i] > TOLERANCE][:3]
        what = "; ".join(f"{MEASUREMENT_NAMES[i]} asked {asked[i]:.1f}, reached {got[i]:.1f}" for i in order)
        raise ConvergenceError("exact reshape", float(residual[worst]), TOLERANCE,
                               f"request {worst} of {residual.size} could not be met"
                               f"{' with the local fields either' if local else ' in the body space'}: {what} on the "
                               "nearest body found (mm, kg; the residual is in units of 1 mm and 0.1 kg). Check the "
                               "values, or call with exact=False for the model's nearest body")
    return out
