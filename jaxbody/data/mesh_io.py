"""Reading and writing triangle meshes, keeping vertex order intact.

Registered body meshes are only useful if vertex i means the same point on
every body, so the readers here never merge, reorder or drop vertices (unlike
a default ``trimesh.load``). Writers are atomic (:mod:`jaxbody.data.atomic`):
a file appears whole or not at all.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxbody.data.atomic import atomic_write_bytes

__all__ = ["read_mesh", "read_obj", "read_points", "write_mesh", "mesh_bytes", "MESH_FORMATS"]

MESH_FORMATS = ("obj", "ply", "glb", "stl", "off")


def read_obj(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) float64 and 0-based triangle faces (F, 3) int32 of an OBJ file.

    Extra per-vertex values (such as ``v x y z r g b`` colours) are ignored;
    polygons with more than 3 corners are rejected rather than silently split.
    """
    path = Path(path)
    verts, faces = [], []
    with open(path, "r", errors="replace") as fh:
        for lineno, line in enumerate(fh, 1):
            if line.startswith("v "):
                parts = line.split()
                if len(parts) < 4:
                    raise ValueError(f"{path}:{lineno}: a vertex line needs 3 coordinates: {line.strip()!r}")
                verts.append(parts[1:4])
            elif line.startswith("f "):
                corners = [c.split("/")[0] for c in line.split()[1:]]
                if len(corners) != 3:
                    raise ValueError(
                        f"{path}:{lineno}: face with {len(corners)} corners; jaxbody needs triangle "
                        "meshes (triangulate it first, e.g. trimesh or Blender)"
                    )
                faces.append(corners)
    if not verts:
        raise ValueError(f"{path}: no vertices found (is it an OBJ file?)")
    try:
        v = np.asarray(verts, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    except ValueError as e:
        raise ValueError(f"{path}: malformed vertex or face entry ({e})") from e
    f = np.where(f > 0, f - 1, f + len(v))  # OBJ is 1-based; negatives count from the end
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        raise ValueError(f"{path}: a face refers to a vertex that does not exist")
    return v, f.astype(np.int32)


def read_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangle faces of an OBJ, PLY, STL, OFF or GLB file, in file order."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no mesh file at {path}")
    if path.suffix.lower() == ".obj":
        return read_obj(path)
    import trimesh

    mesh = trimesh.load(path, process=False, force="mesh")
    faces = np.asarray(mesh.faces)
    if faces.ndim != 2 or (faces.size and faces.shape[1] != 3):
        raise ValueError(f"{path}: jaxbody needs a triangle mesh")
    return np.asarray(mesh.vertices, dtype=np.float64), faces.astype(np.int32)


def read_points(path: str | Path) -> np.ndarray:
    """(N, 3) points of a scan file: a mesh's vertices or a point cloud (.ply, .obj, .stl, .off, .xyz)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no scan file at {path}")
    if path.suffix.lower() == ".obj":
        return read_obj_points(path)
    if path.suffix.lower() == ".xyz":
        return np.loadtxt(path, usecols=(0, 1, 2), ndmin=2)
    import trimesh

    try:
        loaded = trimesh.load(path, process=False)
    except Exception as e:  # trimesh raises many types for unreadable files
        raise ValueError(f"{path} could not be read as a scan ({type(e).__name__}: {e})") from e
    if isinstance(loaded, trimesh.Scene):
        loaded = loaded.to_geometry() if hasattr(loaded, "to_geometry") else loaded.dump(concatenate=True)
    return np.asarray(loaded.vertices, dtype=np.float64)


def read_obj_points(path: Path) -> np.ndarray:
    """The vertices of an OBJ file, whatever its faces (quads and n-gons allowed)."""
    verts = [ln.split()[1:4] for ln in open(path, errors="replace") if ln.startswith("v ")]
    try:
        return np.asarray(verts, dtype=np.float64).reshape(-1, 3)
    except ValueError as e:
        raise ValueError(f"{path}: malformed vertex line ({e})") from e


def mesh_bytes(vertices: np.ndarray, faces: np.ndarray, file_type: str) -> bytes:
    """A mesh encoded as one of MESH_FORMATS (trimesh's exporters), vertex order kept."""
    import trimesh

    if file_type not in MESH_FORMATS:
        raise ValueError(f"cannot write a {file_type!r} mesh: use one of {', '.join(MESH_FORMATS)}")
    mesh = trimesh.Trimesh(np.asarray(vertices, dtype=np.float64), np.asarray(faces), process=False)
    data = mesh.export(file_type=file_type)
    return data if isinstance(data, bytes) else data.encode()


def write_mesh(path: str | Path, vertices: np.ndarray, faces: np.ndarray) -> Path:
    """Write a mesh (format from the suffix: .obj, .ply, .glb, .stl, .off), atomically. Returns the path."""
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in MESH_FORMATS:
        raise ValueError(f"cannot write {path.name}: use a .obj, .ply, .glb, .stl or .off file name")
    return atomic_write_bytes(path, mesh_bytes(vertices, faces, fmt))
