"""SPRING-format data: registered mesh folders and the release's control points.

The SPRING bodies (Yang et al. 2014) are licence-gated: users download them,
jaxbody never ships them. This module reads what such a download unpacks to
(``female/*.obj`` and ``male/*.obj``, or one flat folder of OBJ files sharing
one topology) and the control-point measurement file of the Zeng, Fu and Chao
release (``body_control_points.txt``).
"""

from __future__ import annotations

from pathlib import Path

import jax.numpy as jnp
import numpy as np

from jaxbody.dataset import BodyDataset, place_on_floor
from jaxbody.measure import MEASUREMENT_NAMES, MeasurementDefinition, closed_surface
from jaxbody.mesh_io import read_obj

__all__ = ["load_spring_folder", "read_control_points", "parse_control_points", "RELEASE_NAMES"]

#: Spellings of the release's control-point file -> jaxbody's measurement keys.
RELEASE_NAMES = {
    "neck_shoulder_elbow_wirst": "neck_shoulder_elbow_wrist",
    "croth_knee_floor": "crotch_knee_floor",
    "mid_upper_arm": "upper_arm",
}
#: Density (kg/m^3) the release multiplies the mesh volume by to get weight.
RELEASE_DENSITY = 1026.0


def load_spring_folder(folder: str | Path, *, sex: str | None = None, limit: int | None = None) -> BodyDataset:
    """Load registered OBJ meshes of one topology from a SPRING-style folder.

    Args:
        folder: a folder holding ``female/`` and/or ``male/`` subfolders of
            ``*.obj`` files, or a flat folder of ``*.obj`` files.
        sex: for a flat folder, the sex of its bodies (required there); for a
            sexed folder, load only that sex (both when None).
        limit: load at most this many files per sex (sorted by name).

    The first file whose vertex count or faces differ from the first mesh's is
    named in the error.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"no folder at {folder}")
    groups: list[tuple[str, list[Path]]] = []
    sexed = [s for s in ("female", "male") if (folder / s).is_dir()]
    if sexed:
        for s in sexed:
            if sex is None or s == sex:
                groups.append((s, sorted((folder / s).glob("*.obj"))))
    else:
        if sex not in ("female", "male"):
            raise ValueError(
                f"{folder} has no female/ or male/ subfolder: say which sex its meshes are (sex='female' or 'male')"
            )
        groups.append((sex, sorted(folder.glob("*.obj"))))
    if limit is not None:
        groups = [(s, files[:limit]) for s, files in groups]
    files = [(s, f) for s, fs in groups for f in fs]
    if not files:
        raise ValueError(f"no .obj files found in {folder}")

    ref_v, ref_f = read_obj(files[0][1])
    verts, sexes, ids = [], [], []
    for s, path in files:
        v, f = read_obj(path)
        if v.shape != ref_v.shape:
            raise ValueError(
                f"{path} has {len(v)} vertices but {files[0][1].name} has {len(ref_v)}: "
                "all meshes must be registered to one topology"
            )
        if f.shape != ref_f.shape or not np.array_equal(f, ref_f):
            raise ValueError(f"{path} has different faces from {files[0][1].name}: all meshes must share one topology")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{path} has NaN or infinite vertex coordinates")
        verts.append(v)
        sexes.append(s)
        ids.append(path.stem)
    return BodyDataset(
        vertices=place_on_floor(np.stack(verts)),
        faces=ref_f,
        sex=np.array(sexes),
        ids=np.array(ids),
        provenance=dict(source="spring_folder", folder=str(folder.resolve()), n_files=len(files)),
    )


def parse_control_points(path: str | Path) -> dict[str, list[tuple[list[int], list[float]]]]:
    """The release's control-point paths: {release name: [(vertex indices, weights), ...]}.

    Format: a ``#name`` line, a count, then one row per point: ``1 v w`` (a
    vertex), ``2 a b wa wb`` (a point on an edge) or ``3 a b c wa wb wc`` (a
    point in a face); vertex indices are 0-based.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no control-point file at {path}")
    lines = [ln.strip() for ln in path.read_text().splitlines()]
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
