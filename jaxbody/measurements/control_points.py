"""The SPRING release's control-point measurement file (``body_control_points.txt``).

The Zeng, Fu and Chao release defines its 18 length measurements on the SPRING
topology as paths of surface points; this reads that file into a
:class:`~jaxbody.measurements.definition.MeasurementDefinition` (weight: the
enclosed volume times the release's density). It is the operational meaning
of each measurement name.
"""

from __future__ import annotations

from pathlib import Path

import jax.numpy as jnp
import numpy as np

from jaxbody.data.mesh_graph import closed_surface
from jaxbody.measurements.definition import MeasurementDefinition
from jaxbody.measurements.names import MEASUREMENT_NAMES

__all__ = ["read_control_points", "parse_control_points", "RELEASE_NAMES", "RELEASE_DENSITY"]

#: Spellings of the release's control-point file -> jaxbody's measurement keys.
RELEASE_NAMES = {
    "neck_shoulder_elbow_wirst": "neck_shoulder_elbow_wrist",
    "croth_knee_floor": "crotch_knee_floor",
    "mid_upper_arm": "upper_arm",
}
#: Density (kg/m^3) the release multiplies the mesh volume by to get weight.
RELEASE_DENSITY = 1026.0


def parse_control_points(path: str | Path) -> dict[str, list[tuple[list[int], list[float]]]]:
    """The release's control-point paths: {release name: [(vertex indices, weights), ...]}.

    Format: a ``#name`` line, a count, then one row per point: ``1 v w`` (a
    vertex), ``2 a b wa wb`` (a point on an edge) or ``3 a b c wa wb wc`` (a
    point in a face); vertex indices are 0-based.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no control-point file at {path}")
    if path.is_dir():
        raise ValueError(f"{path} is a folder, not a control-point file")
    try:
        lines = [ln.strip() for ln in path.read_text().splitlines()]
    except UnicodeDecodeError as e:
        raise ValueError(f"{path} is not a control-point file (it is not text)") from e
    paths: dict[str, list] = {}
    i = 0
    while i < len(lines):
        if not lines[i]:
            i += 1
            continue
        if not lines[i].startswith("#"):
            raise ValueError(f"{path}:{i + 1}: expected a '#name' line, got {lines[i]!r}")
        name = lines[i][1:].strip()
        try:
            count = int(lines[i + 1])
        except (IndexError, ValueError):
            raise ValueError(f"{path}:{i + 2}: expected the point count of {name!r}") from None
        rows = []
        for j in range(count):
            lineno = i + 3 + j
            if lineno - 1 >= len(lines):
                raise ValueError(f"{path}: {name!r} announces {count} points but the file ends after {j}")
            parts = lines[lineno - 1].split()
            try:
                t = int(parts[0])
                if t not in (1, 2, 3) or len(parts) != 1 + 2 * t:
                    raise ValueError
                idx = [int(x) for x in parts[1 : 1 + t]]
                w = [float(x) for x in parts[1 + t :]]
            except (ValueError, IndexError):
                raise ValueError(f"{path}:{lineno}: malformed control point {lines[lineno - 1]!r}") from None
            rows.append((idx, w))
        paths[name] = rows
        i += 2 + count
    return paths


def read_control_points(
    path: str | Path, faces: np.ndarray, reference_vertices: np.ndarray, *, density: float = RELEASE_DENSITY
) -> MeasurementDefinition:
    """A :class:`MeasurementDefinition` from the release's control-point file.

    Args:
        path: the control-point file (18 paths; weight comes from the volume).
        faces: (F, 3) triangles of the topology (for the volume).
        reference_vertices: (V, 3) a body of the topology (e.g. the mean); it
            fixes the vertex count and the plane of each loop (tape variant).
        density: kg/m^3 for the weight (the release uses 1026).

    A path whose last point repeats its first is a closed loop; others are open.
    """
    raw = parse_control_points(path)
    reference_vertices = np.asarray(reference_vertices, dtype=np.float64)
    n_vertices = len(reference_vertices)
    named = {RELEASE_NAMES.get(k, k): v for k, v in raw.items()}
    unknown = sorted(set(named) - set(MEASUREMENT_NAMES))
    if unknown:
        raise ValueError(f"{path}: unknown measurement names {unknown}; expected names of {MEASUREMENT_NAMES}")
    missing = sorted(set(MEASUREMENT_NAMES[1:]) - set(named))
    if missing:
        raise ValueError(f"{path}: no path for {missing}")

    pv, pw, nxt, pm = [], [], [], []
    kinds = ["volume"] + ["open"] * 18
    basis = np.zeros((len(MEASUREMENT_NAMES), 2, 3))
    for m, name in enumerate(MEASUREMENT_NAMES):
        if name == "weight":
            continue
        rows = named[name]
        closed = len(rows) > 2 and rows[0] == rows[-1]
        if closed:
            rows = rows[:-1]
            kinds[m] = "closed"
        start = len(pv)
        for idx, w in rows:
            if max(idx) >= n_vertices or min(idx) < 0:
                raise ValueError(
                    f"{path}: {name!r} uses vertex {max(idx)} but the mesh has {n_vertices} vertices: "
                    "the control points are for another topology"
                )
            pv.append(idx + [idx[0]] * (3 - len(idx)))
            pw.append(w + [0.0] * (3 - len(w)))
            pm.append(m)
        end = len(pv)
        nxt += list(range(start + 1, end)) + [start if closed else end - 1]
        if closed:
            pts = np.einsum("pk,pkd->pd", np.array(pw[start:end]), reference_vertices[np.array(pv[start:end])])
            basis[m] = _plane_basis(pts)
    return MeasurementDefinition(
        point_vertices=jnp.asarray(pv, dtype=jnp.int32),
        point_weights=jnp.asarray(pw, dtype=jnp.float32),
        point_next=jnp.asarray(nxt, dtype=jnp.int32),
        point_measurement=jnp.asarray(pm, dtype=jnp.int32),
        plane_basis=jnp.asarray(basis, dtype=jnp.float32),
        volume_faces=jnp.asarray(closed_surface(faces, n_vertices)),
        n_vertices=n_vertices,
        kinds=tuple(kinds),
        density=float(density),
        topology="spring",
    )


def _plane_basis(points: np.ndarray) -> np.ndarray:
    """Two orthonormal axes spanning the best-fit plane of a loop (2, 3)."""
    centred = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    return vt[:2]
