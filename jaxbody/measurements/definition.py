"""Where the 19 measurements lie on one mesh topology: :class:`MeasurementDefinition`.

A definition fixes, on one topology, what each of the 19 measurements is: a
path of surface points (each a vertex, a point on an edge or a point inside a
face, as fixed barycentric weights of up to 3 vertices), with a kind:

- ``"open"``: the polyline length of the path;
- ``"closed"``: the length of the closed loop (a circumference);
- ``"vertical_extent"``: the z-extent of the whole mesh (standing height);
- ``"volume"``: the enclosed volume of the mesh (holes capped) times a density,
  in kilograms (body weight).

Definitions are stored as jaxbody container files (:mod:`jaxbody.data.container`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from jaxbody.data.container import read_container, write_container
from jaxbody.errors import FileFormatError
from jaxbody.measurements.names import N_MEASUREMENTS

__all__ = ["MeasurementDefinition", "KINDS", "ARRAY_FIELDS", "save_definition", "read_definition",
           "definition_header", "definition_from_arrays"]

KINDS: tuple[str, ...] = ("open", "closed", "vertical_extent", "volume")
ARRAY_FIELDS = ("point_vertices", "point_weights", "point_next", "point_measurement", "plane_basis", "volume_faces")
FORMAT = "jaxbody.MeasurementDefinition"
FORMAT_VERSION = 1
DENSITY_RANGE = (800.0, 1200.0)  # kg/m^3: whole bodies lie near 1000 to 1100 (fat 900, muscle 1060)


class MeasurementDefinition(eqx.Module):
    """Where the 19 measurements lie on one mesh topology.

    Attributes:
        point_vertices: (P, 3) int32 vertex indices of every path point (a vertex
            point repeats its index with zero weights).
        point_weights: (P, 3) float32 barycentric weights, rows summing to 1.
        point_next: (P,) int32 index of the point each point connects to (itself
            at the end of an open path, the first point at the end of a loop).
        point_measurement: (P,) int32 index into MEASUREMENT_NAMES.
        plane_basis: (19, 2, 3) float32 orthonormal in-plane axes of each closed
            loop (used by the tape-measure variant; zeros for other kinds).
        volume_faces: (Fv, 3) int32 closed triangle surface for the volume.
        n_vertices: vertex count of the topology.
        kinds: kind of each of the 19 measurements (see KINDS).
        density: kg/m^3 used for the weight.
        topology: short name of the topology ("anny", "spring", ...).
        name: which definition of the topology this is ("anny-female" and
            "anny-male" for the shipped ones, carried from the release's mean
            mesh of that sex; empty when unnamed).
    """

    point_vertices: Int[Array, "P 3"]
    point_weights: Float[Array, "P 3"]
    point_next: Int[Array, " P"]
    point_measurement: Int[Array, " P"]
    plane_basis: Float[Array, "19 2 3"]
    volume_faces: Int[Array, "Fv 3"]
    n_vertices: int = eqx.field(static=True)
    kinds: tuple[str, ...] = eqx.field(static=True)
    density: float = eqx.field(static=True, default=1026.0)
    topology: str = eqx.field(static=True, default="custom")
    name: str = eqx.field(static=True, default="")

    def __check_init__(self):
        if len(self.kinds) != N_MEASUREMENTS or any(k not in KINDS for k in self.kinds):
            raise ValueError(f"kinds must be 19 entries from {KINDS}, got {self.kinds!r}")
        p = self.point_vertices.shape[0]
        if self.point_weights.shape != (p, 3) or self.point_next.shape != (p,) or self.point_measurement.shape != (p,):
            raise ValueError("point_vertices, point_weights, point_next and point_measurement disagree in length")
        if self.plane_basis.shape != (N_MEASUREMENTS, 2, 3):
            raise ValueError(f"plane_basis must have shape (19, 2, 3), got {self.plane_basis.shape}")
        if self.volume_faces.ndim != 2 or self.volume_faces.shape[1] != 3:
            raise ValueError(f"volume_faces must be triangles (Fv, 3), got {self.volume_faces.shape}")
        if not DENSITY_RANGE[0] <= self.density <= DENSITY_RANGE[1]:
            raise ValueError(f"density must be a body's, {DENSITY_RANGE[0]:g} to {DENSITY_RANGE[1]:g} kg/m^3 (the "
                             f"release uses 1026), got {self.density}")
        if isinstance(self.point_vertices, jax.core.Tracer):
            return  # rebuilt inside a transformation: checked when it was made
        n, pv, pn = self.n_vertices, np.asarray(self.point_vertices), np.asarray(self.point_next)
        pm, pw, vf = np.asarray(self.point_measurement), np.asarray(self.point_weights), np.asarray(self.volume_faces)
        if p and (pv.min() < 0 or pv.max() >= n or pn.min() < 0 or pn.max() >= p or pm.min() < 0
                  or pm.max() >= N_MEASUREMENTS):
            raise ValueError(f"path points must name vertices below {n}, points below {p} and measurements "
                             f"below {N_MEASUREMENTS}")
        if not np.isfinite(pw).all() or (p and np.abs(pw.sum(1) - 1.0).max() > 1e-3):
            raise ValueError("point_weights must be finite barycentric weights, each row summing to 1")
        if vf.size and (vf.min() < 0 or vf.max() >= n):
            raise ValueError(f"volume_faces must name vertices below {n}")



def definition_header(definition: MeasurementDefinition) -> dict:
    """The definition's non-array fields, JSON-serializable."""
    return dict(n_vertices=definition.n_vertices, kinds=list(definition.kinds), density=definition.density,
                topology=definition.topology, name=definition.name)


def definition_from_arrays(header: Mapping, arrays: Mapping) -> MeasurementDefinition:
    """A definition from its header fields and its arrays (as :func:`definition_header` and ARRAY_FIELDS).

    Raises ValueError (or KeyError, TypeError) when a field is missing or malformed; file readers turn
    those into their own FileFormatError.
    """
    return MeasurementDefinition(
        point_vertices=jnp.asarray(arrays["point_vertices"], dtype=jnp.int32),
        point_weights=jnp.asarray(arrays["point_weights"], dtype=jnp.float32),
        point_next=jnp.asarray(arrays["point_next"], dtype=jnp.int32),
        point_measurement=jnp.asarray(arrays["point_measurement"], dtype=jnp.int32),
        plane_basis=jnp.asarray(arrays["plane_basis"], dtype=jnp.float32),
        volume_faces=jnp.asarray(arrays["volume_faces"], dtype=jnp.int32),
        n_vertices=int(header["n_vertices"]),
        kinds=tuple(header["kinds"]),
        density=float(header["density"]),
        topology=str(header["topology"]),
        name=str(header.get("name", "")),  # absent in files written before definitions were named
    )


def save_definition(definition: MeasurementDefinition, path: str | Path, *, meta: Mapping | None = None) -> Path:
    """Write a definition as one container file (.npz), atomically."""
    arrays = {f: np.asarray(getattr(definition, f)) for f in ARRAY_FIELDS}
    write_container(path, FORMAT, FORMAT_VERSION, dict(definition_header(definition), meta=dict(meta or {})),
                    arrays, compress=True)
    return Path(path)


def read_definition(path: str | Path) -> MeasurementDefinition:
    """Load a definition written by :func:`save_definition` (checksum verified)."""
    remedy = "derive or save the definition again"
    header, arrays = read_container(path, FORMAT, FORMAT_VERSION, required=ARRAY_FIELDS, remedy=remedy)
    try:
        return definition_from_arrays(header, arrays)
    except (KeyError, TypeError, ValueError) as e:
        raise FileFormatError(f"{path} does not hold a valid measurement definition ({e}): {remedy}") from e
