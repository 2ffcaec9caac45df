"""The 19 anthropometric measurements of Table 1, as pure JAX functions of a mesh.

A :class:`MeasurementDefinition` fixes, on one mesh topology, what each of the
19 measurements is: a path of surface points (each a vertex, a point on an edge
or a point inside a face, as fixed barycentric weights of up to 3 vertices),
with a kind:

- ``"open"``: the polyline length of the path;
- ``"closed"``: the length of the closed loop (a circumference);
- ``"vertical_extent"``: the z-extent of the whole mesh (standing height);
- ``"volume"``: the enclosed volume of the mesh (holes capped) times a density,
  in kilograms (body weight).

Because the points are fixed on the topology, a measurement is a smooth
function of the vertex positions: :func:`measure` is jit-able, vmap-able over
bodies and differentiable in the vertices. Lengths come out in millimetres,
weight in kilograms; vertices go in in metres.

Closed loops can also be measured as a tape measure would (``tape=True``): the
perimeter of the convex hull of the loop in its plane, computed with Cauchy's
formula (the perimeter of a convex set is the integral of its support function
over the directions), which keeps it differentiable and free of data-dependent
control flow.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

__all__ = [
    "MEASUREMENT_NAMES",
    "LENGTH_NAMES",
    "KINDS",
    "MeasurementDefinition",
    "measure",
    "measure_batch",
    "as_dict",
    "load_definition",
    "save_definition",
]

#: The 19 measurements of Table 1 of Zeng, Fu and Chao (2017), in this order
#: everywhere in jaxbody (arrays of shape (..., 19) follow it).
MEASUREMENT_NAMES: tuple[str, ...] = (
    "weight",
    "height",
    "neck",
    "chest",
    "belly_button_waist",
    "gluteal_hip",
    "neck_shoulder_elbow_wrist",
    "crotch_knee_floor",
    "across_back_shoulder_neck",
    "neck_to_gluteal_hip",
    "natural_waist",
    "maximum_hip",
    "natural_waist_rise",
    "shoulder_to_midhand",
    "upper_arm",
    "wrist",
    "outer_natural_waist_to_floor",
    "knee",
    "maximum_thigh",
)
#: The 18 measurements that are lengths (mm); ``weight`` (kg) is the other one.
LENGTH_NAMES: tuple[str, ...] = MEASUREMENT_NAMES[1:]
KINDS: tuple[str, ...] = ("open", "closed", "vertical_extent", "volume")
N_MEASUREMENTS = len(MEASUREMENT_NAMES)
_TAPE_DIRECTIONS = 512  # Cauchy-formula quadrature; error below 1e-4 relative.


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

    def __check_init__(self):
        if len(self.kinds) != N_MEASUREMENTS or any(k not in KINDS for k in self.kinds):
            raise ValueError(f"kinds must be 19 entries from {KINDS}, got {self.kinds!r}")
        p = self.point_vertices.shape[0]
        if self.point_weights.shape != (p, 3) or self.point_next.shape != (p,):
            raise ValueError("point_vertices, point_weights and point_next disagree in length")


def _check_vertices(definition: MeasurementDefinition, vertices) -> None:
    shape = tuple(vertices.shape)
    if len(shape) != 2 or shape[1] != 3:
        raise ValueError(f"vertices must have shape (V, 3), got {shape}")
    if shape[0] != definition.n_vertices:
        raise ValueError(
            f"the mesh has {shape[0]} vertices but the {definition.topology!r} measurement "
            f"definition is for {definition.n_vertices}: measure it with the definition "
            "of its own topology"
        )


def path_points(definition: MeasurementDefinition, vertices: Float[Array, "V 3"]) -> Float[Array, "P 3"]:
    """The (P, 3) positions of all path points on a body (metres)."""
    return jnp.einsum("pk,pkd->pd", definition.point_weights, vertices[definition.point_vertices])


def _safe_norm(x):
    # Zero-length segments (a path's end links to itself) must not give NaN gradients.
    sq = jnp.sum(x * x, axis=-1)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def _path_lengths(definition, points):
    seg = _safe_norm(points[definition.point_next] - points)
    return jax.ops.segment_sum(seg, definition.point_measurement, num_segments=N_MEASUREMENTS)


def _tape_lengths(definition, points):
    # Support function h(theta) of each loop in its plane; perimeter = int h dtheta.
    theta = jnp.linspace(0.0, 2 * jnp.pi, _TAPE_DIRECTIONS, endpoint=False)
    basis = definition.plane_basis[definition.point_measurement]  # (P, 2, 3)
    uv = jnp.einsum("pkd,pd->pk", basis, points)  # (P, 2)
    proj = uv[:, :1] * jnp.cos(theta) + uv[:, 1:] * jnp.sin(theta)  # (P, T)
    support = jax.ops.segment_max(proj, definition.point_measurement, num_segments=N_MEASUREMENTS)
    support = jnp.where(jnp.isfinite(support), support, 0.0)
    return support.sum(axis=1) * (2 * jnp.pi / _TAPE_DIRECTIONS)


def enclosed_volume(faces: Int[Array, "F 3"], vertices: Float[Array, "V 3"]) -> Float[Array, ""]:
    """Volume (m^3) enclosed by a closed, outward-oriented triangle surface."""
    # Translating to the centroid first keeps float32 round-off small.
    v = vertices - jnp.mean(vertices, axis=0)
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    return jnp.abs(jnp.sum(jnp.einsum("fd,fd->f", a, jnp.cross(b, c)))) / 6.0


def measure(
    definition: MeasurementDefinition, vertices: Float[Array, "V 3"], *, tape: bool = False
) -> Float[Array, "19"]:
    """The 19 measurements of one body, in MEASUREMENT_NAMES order.

    Args:
        definition: the topology's measurement definition.
        vertices: (V, 3) vertex positions in metres.
        tape: measure circumferences as a tape measure would (convex hull of
            the loop in its plane) instead of along the surface section.

    Returns:
        (19,) lengths in mm, weight in kg.
    """
    _check_vertices(definition, vertices)
    vertices = jnp.asarray(vertices, dtype=jnp.float32)
    points = path_points(definition, vertices)
    lengths = _path_lengths(definition, points)
    if tape:
        closed = jnp.array([k == "closed" for k in definition.kinds])
        lengths = jnp.where(closed, _tape_lengths(definition, points), lengths)
    z = vertices[:, 2]
    extent = jnp.max(z) - jnp.min(z)
    weight = enclosed_volume(definition.volume_faces, vertices) * definition.density
    out = []
    for i, kind in enumerate(definition.kinds):
        if kind in ("open", "closed"):
            out.append(lengths[i] * 1000.0)
        elif kind == "vertical_extent":
            out.append(extent * 1000.0)
        else:
            out.append(weight)
    return jnp.stack(out)


def measure_batch(
    definition: MeasurementDefinition, vertices: Float[Array, "N V 3"], *, tape: bool = False, chunk: int = 256
) -> Float[np.ndarray, "N 19"]:
    """Measure many bodies (jit + vmap, in chunks to bound memory). Returns numpy."""
    vertices = np.asarray(vertices)
    if vertices.ndim != 3:
        raise ValueError(f"vertices must have shape (N, V, 3), got {vertices.shape}")
    _check_vertices(definition, vertices[0] if len(vertices) else np.zeros((definition.n_vertices, 3)))
    fn = _batched_measure(tape)
    out = [np.asarray(fn(definition, jnp.asarray(vertices[i : i + chunk]))) for i in range(0, len(vertices), chunk)]
    return np.concatenate(out, axis=0) if out else np.zeros((0, N_MEASUREMENTS), np.float32)


_BATCHED = {}


def _batched_measure(tape: bool):
    if tape not in _BATCHED:
        _BATCHED[tape] = eqx.filter_jit(jax.vmap(lambda d, v: measure(d, v, tape=tape), in_axes=(None, 0)))
    return _BATCHED[tape]


def as_dict(values) -> dict[str, float]:
    """A (19,) array as a {name: value} dict in MEASUREMENT_NAMES order."""
    values = np.asarray(values)
    if values.shape != (N_MEASUREMENTS,):
        raise ValueError(f"expected 19 values, got shape {values.shape}")
    return {k: float(v) for k, v in zip(MEASUREMENT_NAMES, values)}


# --- Storage --------------------------------------------------------------------

def save_definition(definition: MeasurementDefinition, path: str | Path, *, meta: Mapping | None = None) -> None:
    """Write a definition as one .npz file (arrays plus a JSON header)."""
    header = dict(
        n_vertices=definition.n_vertices,
        kinds=list(definition.kinds),
        density=definition.density,
        topology=definition.topology,
        meta=dict(meta or {}),
    )
    arrays = {
        f: np.asarray(getattr(definition, f))
        for f in ("point_vertices", "point_weights", "point_next", "point_measurement", "plane_basis", "volume_faces")
    }
    path = Path(path)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, header=np.array(json.dumps(header)), **arrays)
    tmp.replace(path)


def _definition_from_arrays(header: Mapping, arrays: Mapping) -> MeasurementDefinition:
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
    )


def load_definition(name_or_path: str | Path = "anny", mesh: tuple | None = None) -> MeasurementDefinition:
    """Load a measurement definition.

    Args:
        name_or_path: ``"anny"`` for the shipped Anny-topology definition, a
            path to a saved definition (.npz), or a path to a SPRING-release
            control-point file (``body_control_points.txt``).
        mesh: ``(vertices, faces)`` of a body of the topology (metres), needed
            for a control-point file only: the file names vertices, and the
            weight needs the faces.
    """
    if str(name_or_path) == "anny":
        path = Path(__file__).parent / "definitions" / "anny.npz"
    else:
        path = Path(name_or_path)
        if not path.exists():
            raise FileNotFoundError(
                f"no measurement definition at {path}: pass 'anny' or the path of a definition file"
            )
        if path.suffix != ".npz":
            from jaxbody.spring import read_control_points

            if mesh is None:
                raise ValueError(f"{path} is a control-point file: it needs the mesh it is measured on, "
                                 "load_definition(path, mesh=(vertices, faces))")
            vertices, faces = mesh
            return read_control_points(path, faces, vertices)
    try:
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(str(z["header"]))
            arrays = {k: z[k] for k in z.files if k != "header"}
    except Exception as e:  # zip, key or JSON errors all mean the same to a user
        raise ValueError(f"{path} is not a readable measurement definition: {e}") from e
    return _definition_from_arrays(header, arrays)


def closed_surface(faces: Int[np.ndarray, "F 3"], n_vertices: int) -> np.ndarray:
    """Faces of a closed, consistently wound surface for the volume.

    Every hole (boundary loop) of the topology is capped by a fan of triangles
    from its first vertex, and the winding is made consistent, so that the
    divergence-theorem volume of :func:`enclosed_volume` is the enclosed one.
    A topology-only operation: it does not look at vertex positions.
    """
    import trimesh

    faces = np.asarray(faces, dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must be triangles of shape (F, 3), got {faces.shape}")
    # Directed boundary edges: those whose reverse is not an edge.
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = directed[:, 0] * n_vertices + directed[:, 1]
    rkey = directed[:, 1] * n_vertices + directed[:, 0]
    undirected = np.sort(directed, axis=1)
    _, counts = np.unique(undirected[:, 0] * n_vertices + undirected[:, 1], return_inverse=False, return_counts=True)
    caps = []
    if np.any(counts == 1):
        boundary = directed[~np.isin(key, rkey)]
        nxt = {int(a): int(b) for a, b in boundary}
        seen = set()
        for start in list(nxt):
            if start in seen:
                continue
            loop = [start]
            seen.add(start)
            while nxt.get(loop[-1], start) != start:
                loop.append(nxt[loop[-1]])
                if loop[-1] in seen:
                    break
                seen.add(loop[-1])
            # Reverse so the cap's winding matches the surface around the hole.
            loop = loop[::-1]
            caps += [(loop[0], loop[i], loop[i + 1]) for i in range(1, len(loop) - 1)]
    closed = np.concatenate([faces, np.asarray(caps, dtype=np.int64).reshape(-1, 3)])
    mesh = trimesh.Trimesh(np.zeros((n_vertices, 3)), closed, process=False)
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
    return np.asarray(mesh.faces, dtype=np.int32)
