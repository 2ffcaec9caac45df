"""Reshape: from a few measurements to a body mesh, the online path.

:func:`reshape` checks the request, imputes what is missing (the model's
Imputer), builds the vertices through the jit-compiled core
(:func:`jaxbody.online.maps.reshape_vertices`, one matrix product) and
measures the result. The reference path (``solver="reference"``) goes through
the per-facet maps and the CG vertex solve instead, as the paper does.

Functions here take the model as their first argument and use its fields
only; :class:`~jaxbody.model.body_model.BodyModel` offers :func:`reshape` as
its method.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Float

from jaxbody.data.mesh_graph import place_on_floor
from jaxbody.deformation.vertex_solve import make_solver, vertices_from_deformations
from jaxbody.measurements.features import standardize, transform
from jaxbody.measurements.measure import measure_batch
from jaxbody.measurements.names import MEASUREMENT_NAMES
from jaxbody.model.body_model import BodyModel
from jaxbody.model.maps import DEFAULT_METHOD, check_method
from jaxbody.online.basis_measure import measure_features
from jaxbody.online.exact import exact_vertices
from jaxbody.online.maps import apply_facet_maps, collapsed_vertices, features_of
from jaxbody.online.prepare import check_answer, prepare

__all__ = ["Body", "reshape", "reshape_vertices_reference"]

CHUNK = 1000  # bodies per block of a batch: measured together, built together


def reshape_vertices_reference(model: BodyModel, x: Float[np.ndarray, "19"], method: str = DEFAULT_METHOD,
                               *, float64: bool = True, solver=None) -> np.ndarray:
    """The same body through per-facet deformations and a CG solve (the reference path), (V, 3) float32 numpy.

    solver: a prebuilt ``make_solver(model.template, model.faces)``, to reuse across calls.

    Raises:
        ConvergenceError: the vertex solve did not converge.
    """
    check_method(model.methods, method)
    mm = model.methods[method]
    if mm.w is None:
        raise ValueError("this is a compact model (no per-facet maps): the reference solver needs the full one, "
                         "which `jaxbody train` builds; use solver='collapsed'")
    q = apply_facet_maps(mm.w, mm.q0, jnp.asarray(x, jnp.float32))
    if solver is None:
        solver = make_solver(np.asarray(model.template), np.asarray(model.faces))
    v, _ = vertices_from_deformations(solver, q, tol=1e-9 if float64 else 1e-6, float64=float64)
    return np.asarray(place_on_floor(v))


class Body:
    """A reshaped body (or a batch of them).

    vertices: (V, 3) or (B, V, 3) float32 metres; faces: (F, 3);
    used: the 19 values the body was built from, after imputation (mm, kg);
    measured: the 19 values measured on the output mesh (the standing training pose); ``extended``: 21 more
    (:mod:`jaxbody.measurements.sheet`), measured when asked for;
    warnings: what the joint plausibility check (:mod:`jaxbody.measurements.plausibility`) had to say.

    A batch's measured values are computed with the batch; its vertices (165 kB
    a body) are built on first access of ``vertices`` and kept, or streamed in
    blocks by :meth:`iter_vertices` without holding them all.
    """

    def __init__(self, vertices, faces, used: dict, measured: dict, *, build=None, n: int | None = None,
                 warnings: list[str] | None = None):
        self._vertices, self._build, self._n = vertices, build, n
        self.faces, self.used, self.measured = faces, used, measured
        self.warnings = list(warnings or [])
        self._extended = None

    @property
    def vertices(self) -> np.ndarray:
        if self._vertices is None:
            self._vertices = np.concatenate([v for _, v in self.iter_vertices()])
        return self._vertices

    def iter_vertices(self, chunk: int = CHUNK):
        """Yield ``(start, (c, V, 3) vertices)`` blocks of a batch, in order, each built when asked for."""
        if self._vertices is not None or self._build is None:
            v = self.vertices
            yield 0, v if v.ndim == 3 else v[None]
            return
        for start in range(0, self._n, chunk):
            yield start, self._build(start, min(start + chunk, self._n))

    def mesh(self, topology: str = "anny") -> tuple[np.ndarray, np.ndarray]:
        """(vertices, faces) of the body (or batch) on ``topology``: ``anny`` (its own mesh) or ``spring`` (carried
        onto the SPRING release's 12 500 vertices, :mod:`jaxbody.data.output_topology`). Metres, Z up; the
        measurements (``measured``) are those of its own mesh either way."""
        from jaxbody.data.output_topology import on_topology

        return on_topology(self.vertices, self.faces, topology)

    @property
    def extended(self) -> dict:
        """The extended sheet (:mod:`jaxbody.measurements.sheet`: 21 measurements beyond the 19, ISO 8559-1
        names, mm) of the body, measured on first access: {name: value}, or {name: (n,) array} for a batch."""
        if self._extended is None:
            from jaxbody.measurements.sheet import EXTENDED_NAMES, measure_extended

            rows = np.concatenate([np.asarray(measure_extended(v)) for _, v in self.iter_vertices()])
            single = self._vertices is not None and self._vertices.ndim == 2
            self._extended = {k: (float(rows[0, i]) if single else rows[:, i]) for i, k in enumerate(EXTENDED_NAMES)}
        return self._extended

    def save(self, path, *, pose: str = "a", topology: str = "anny"):
        """Write one body (format from the suffix: .obj, .ply, .stl, .off, or .glb, rigged with Anny's skeleton
        placed for this body) in ``pose`` (a, t, relaxed, sitting: :mod:`jaxbody.deformation.named_poses`) on
        ``topology``; ``measured`` stays the standing training pose's. Returns the path."""
        from jaxbody.online.export import save_body

        return save_body(path, self.vertices, self.faces, pose=pose, topology=topology)

    def __repr__(self):
        shape = "(%d, V, 3)" % self._n if self._n is not None else "(V, 3)"
        return f"Body(vertices {shape}, faces {np.shape(self.faces)}, {len(self.used)} measurements)"


@jax.jit
def _measured_rows(basis, feature_mean, feature_std, rows):
    return measure_features(basis, standardize(transform(rows), feature_mean, feature_std))


@jax.jit
def _vertices_rows(maps, feature_mean, feature_std, rows):
    return collapsed_vertices(maps, standardize(transform(rows), feature_mean, feature_std))


def _padded(fn, first, model, rows):
    """``fn(first, mean, std, rows)``, a short block padded to a power of two: any batch size uses one of a
    handful of compiled shapes (a new shape would compile for about a second)."""
    size = CHUNK if len(rows) == CHUNK else 1 << max(len(rows) - 1, 0).bit_length()
    padded = np.concatenate([rows, np.repeat(rows[-1:], size - len(rows), axis=0)])
    return np.asarray(fn(first, model.feature_mean, model.feature_std, padded))[:len(rows)]


def reshape(model: BodyModel, measurements: dict, method: str = DEFAULT_METHOD, *, impute: bool = True,
            solver: str = "collapsed", exact: bool | None = None) -> Body:
    """Build a body from measurements (mm, kg).

    measurements: {name: value} for one person, or {name: array} of equal length
    for many (a batch). Missing measurements are imputed (impute=True) or must all
    be given (impute=False). The request is checked and filled by
    :func:`jaxbody.online.prepare.prepare` (the path every entry point takes),
    and the body it makes is judged on its own measurements
    (:func:`~jaxbody.online.prepare.check_answer`).
    exact: the default (None) is True with the collapsed solver: the method's
    body is moved within the model's body space, and where that falls short by
    each measurement's local field, until its own measurements equal the given
    ones to 0.5 mm and 0.05 kg (:mod:`jaxbody.online.exact`); ``used`` then
    holds the body's own values for the imputed ones, so ``measured`` equals
    ``used``. ``exact=False`` is the paper's mode: the method's body as its
    maps give it (what the Table 2 protocol measures), which misses its inputs
    by millimetres. The reference solver is never exact.

    Raises:
        ValueError: a request (or the body it makes) no person could have; see prepare.
        ConvergenceError: (exact=True) a request the body space cannot reach; the
            message says what was asked and what the nearest body measures.
    """
    check_method(model.methods, method)
    if solver not in ("collapsed", "reference"):
        raise ValueError(f"solver must be 'collapsed' or 'reference', got {solver!r}")
    if exact is None:
        exact = solver == "collapsed"
    if exact and solver != "collapsed":
        raise ValueError("exact=True works in the model's collapsed body space: use solver='collapsed'")
    request = prepare(model, measurements, impute=impute)
    rows, given, batch, warnings = request.rows, request.given, request.batch, list(request.warnings)
    n = len(rows)
    build = None
    if exact:
        result = exact_vertices(model, rows, method, meet=given)
        verts, measured = np.asarray(result.vertices), np.asarray(result.measured)
        # The imputed values are the exact body's own: the nearest body to the method's that has the given ones.
        rows = np.where(given, rows, measured)
    elif solver == "collapsed":
        # Measured from the features (jaxbody.online.basis_measure): the mesh itself is only built when the
        # caller looks at it, so a batch costs its measurements, not 165 kB of fresh memory a body.
        basis = model.measure_bases[method]
        rows32 = rows.astype(np.float32)
        measured = np.concatenate([_padded(_measured_rows, basis, model, rows32[i:i + CHUNK])
                                   for i in range(0, n, CHUNK)])
        maps = model.methods[method]
        build = (lambda i, j: _padded(_vertices_rows, maps, model, rows32[i:j]))  # noqa: E731
        verts = build(0, 1) if not batch else None
    else:
        x = features_of(model, jnp.asarray(rows, jnp.float32))
        ref_solver = make_solver(np.asarray(model.template), np.asarray(model.faces))
        verts = np.stack([reshape_vertices_reference(model, np.asarray(xi), method, solver=ref_solver) for xi in x])
        measured = measure_batch(model.definition, verts)
    check_answer(model, measured)
    pack = (lambda a: {k: a[:, i] for i, k in enumerate(MEASUREMENT_NAMES)}) if batch else (
        lambda a: {k: float(a[0, i]) for i, k in enumerate(MEASUREMENT_NAMES)})
    faces = np.asarray(model.faces)
    if verts is None:
        return Body(None, faces, pack(rows), pack(measured), build=build, n=n, warnings=warnings)
    return Body(verts if batch else verts[0], faces, pack(rows), pack(measured), warnings=warnings)
