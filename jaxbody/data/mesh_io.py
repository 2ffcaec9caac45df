"""Reading and writing triangle meshes, keeping vertex order intact.

Registered body meshes are only useful if vertex i means the same point on
every body, so the readers here never merge, reorder or drop vertices (unlike
a default ``trimesh.load``). Writers are atomic (:mod:`jaxbody.data.atomic`):
a file appears whole or not at all.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from jaxbody.data.atomic import atomic_write_bytes
from jaxbody.data.gltf import Y_UP

__all__ = ["load_mesh", "read_obj", "read_points", "read_scan", "save_mesh", "mesh_bytes", "MESH_FORMATS",
           "MAX_FILE_BYTES", "MAX_SCAN_POINTS", "read_mesh", "write_mesh"]

MESH_FORMATS = ("obj", "ply", "glb", "stl", "off")
MAX_FILE_BYTES = 2 * 2**30  # a mesh or scan file jaxbody reads (a 10-million-point binary PLY is 120 MB)
MAX_SCAN_POINTS = 10_000_000  # points in a scan: 240 MB as float64
# The coarsest float32 coordinate spacing a file may have, as a share of the body's size: 0.1 mm on a 2 m body.
# float32 numbers are 8 mm apart 1e5 m from the origin (scanner and georeferenced frames), and what is lost there
# is lost in the file; relative, so a body written in millimetres (coordinates in the thousands) still reads.
PRECISION = 5e-5
_SINGLE = ("stl", "glb")  # formats that store float32 coordinates whatever the body (a PLY says so in its header)
# glTF is Y-up with the asset's front toward +Z by its specification; every other format here keeps jaxbody's
# Z-up, the body facing -Y. A GLB is written and read through jaxbody.data.gltf.Y_UP.


def _z_up(path: Path, vertices: np.ndarray) -> np.ndarray:
    """A file's coordinates in jaxbody's frame: a glTF's Y-up turned to Z-up, any other format's as written."""
    return vertices @ Y_UP if path.suffix.lower() in (".glb", ".gltf") else vertices


def _stores_single(path: Path) -> bool:
    """Whether a mesh or scan file stores its coordinates as float32."""
    suffix = path.suffix.lower().lstrip(".")
    if suffix in _SINGLE:
        return True
    if suffix != "ply":
        return False  # text formats (OBJ, OFF, XYZ) carry the digits written
    with open(path, "rb") as fh:
        head = fh.read(4096).split(b"end_header")[0].decode("ascii", "replace").split()
    for i, word in enumerate(head[:-2]):
        if word == "property" and head[i + 2] == "x":
            return head[i + 1] in ("float", "float32")
    return False


def _spacing(vertices: np.ndarray) -> float:
    """Metres between neighbouring float32 numbers at the coordinates' largest magnitude."""
    largest = float(np.max(np.abs(vertices))) if len(vertices) else 0.0
    return float(np.spacing(np.float32(min(largest, 3e38))))


def _too_coarse(vertices: np.ndarray) -> bool:
    """Whether float32 coordinates this far out are too coarse for the body's size (PRECISION of it)."""
    return bool(len(vertices)) and _spacing(vertices) > PRECISION * max(float(np.ptp(vertices, axis=0).max()), 1e-9)


def _check_precision(path: Path, vertices: np.ndarray) -> None:
    """Refuse a file whose float32 coordinates are too coarse to measure a body in."""
    if _stores_single(path) and _too_coarse(vertices):
        far = float(np.max(np.abs(vertices)))
        raise ValueError(f"{path} stores its coordinates in single precision (float32), which {far:.3g} m from the "
                         f"origin are {1000 * _spacing(vertices):.1f} mm apart: too coarse to measure. Export it in "
                         "double precision (a PLY of doubles, or OBJ) or with the body moved near the origin")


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
    except (ValueError, OverflowError) as e:
        raise ValueError(f"{path}: malformed vertex or face entry ({e})") from e
    f = np.where(f > 0, f - 1, f + len(v))  # OBJ is 1-based; negatives count from the end
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        raise ValueError(f"{path}: a face refers to a vertex that does not exist")
    return v, f.astype(np.int32)


def _file(path, what: str) -> Path:
    """A readable file's Path, or the error that says why it is not one."""
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"a {what} file is named by a path (str or Path), got {type(path).__name__}")
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no {what} file at {path}")
    if path.is_dir():
        raise ValueError(f"{path} is a folder: name a {what} file")
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise ValueError(f"{path} is {size / 2**30:.1f} GiB, more than the {MAX_FILE_BYTES / 2**30:.0f} GiB a {what} "
                         "file may be: decimate or downsample it first")
    return path


def _trimesh_load(path: Path, what: str, **kwargs):
    import trimesh

    try:
        return trimesh.load(path, process=False, **kwargs)
    except Exception as e:  # trimesh and its format readers raise many types for unreadable files
        raise ValueError(f"{path} could not be read as a {what} ({type(e).__name__}: {e}); is it a whole "
                         f"{path.suffix.lstrip('.').upper() or 'mesh'} file?") from None


def load_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangle faces of an OBJ, PLY, STL, OFF or GLB file, in file order.

    An STL stores each triangle's corners on their own, so its coincident
    corners are merged into vertices, numbered in order of first appearance
    (:func:`jaxbody.data.topology.restore_vertex_order` recovers a known
    topology's numbering from the face order).
    """
    path = _file(path, "mesh")
    if path.suffix.lower() == ".obj":
        return read_obj(path)
    import trimesh

    mesh = _trimesh_load(path, "mesh", force="mesh")
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))))
    vertices = _z_up(path, np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64))
    if not isinstance(mesh, trimesh.Trimesh) or len(vertices) == 0:
        raise ValueError(f"{path}: no mesh found (0 vertices): is it really a {path.suffix} mesh file?")
    if faces.ndim != 2 or (faces.size and faces.shape[1] != 3):
        raise ValueError(f"{path}: jaxbody needs a triangle mesh")
    if path.suffix.lower() == ".stl":
        vertices, first, inverse = np.unique(vertices, axis=0, return_index=True, return_inverse=True)[:3]
        order = np.argsort(first)  # keep the order in which the triangles reach each vertex
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        vertices, faces = vertices[order], rank[np.asarray(inverse).reshape(-1)][faces]
    _check_precision(path, vertices)
    return vertices, faces.astype(np.int32)


def read_points(path: str | Path) -> np.ndarray:
    """(N, 3) points of a scan file: a mesh's vertices or a point cloud (.ply, .obj, .stl, .off, .xyz).

    Raises ValueError for a file that holds no points, more than
    MAX_SCAN_POINTS, or cannot be read.
    """
    import trimesh

    path = _file(path, "scan")
    suffix = path.suffix.lower()
    if suffix == ".obj":
        points = read_obj_points(path)
    elif suffix == ".xyz":
        try:
            points = np.loadtxt(path, usecols=(0, 1, 2), ndmin=2)
        except (ValueError, UnicodeDecodeError, IndexError) as e:
            raise ValueError(f"{path}: an .xyz scan is lines of 'x y z' numbers ({e})") from None
    else:
        loaded = _trimesh_load(path, "scan")
        if isinstance(loaded, trimesh.Scene):
            loaded = loaded.to_geometry() if hasattr(loaded, "to_geometry") else loaded.dump(concatenate=True)
        points = _z_up(path, np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=np.float64).reshape(-1, 3))
    if len(points) == 0:
        raise ValueError(f"{path}: no points found: is it really a {suffix or 'scan'} scan file?")
    if len(points) > MAX_SCAN_POINTS:
        raise ValueError(f"{path} has {len(points)} points, more than {MAX_SCAN_POINTS}: downsample it first "
                         "(for example a voxel grid of 5 mm)")
    _check_precision(path, points)
    return points


def read_scan(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """A scan file's points (N, 3) and, for a mesh with triangles, its faces (F, 3); else None.

    A partial mesh is better fitted by its surface than by its vertices (which
    crowd where the mesh is fine): ``fit_scan(..., faces=faces)`` samples it.
    Raises ValueError as :func:`read_points` does.
    """
    import trimesh

    points = read_points(path)
    if Path(path).suffix.lower() == ".xyz":
        return points, None
    loaded = _trimesh_load(Path(path), "scan")
    if isinstance(loaded, trimesh.Scene):
        loaded = loaded.to_geometry() if hasattr(loaded, "to_geometry") else loaded.dump(concatenate=True)
    faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))), np.int64).reshape(-1, 3)
    vertices = _z_up(Path(path), np.asarray(getattr(loaded, "vertices", points), np.float64).reshape(-1, 3))
    if len(faces) == 0:
        return points, None
    return vertices, faces


def read_obj_points(path: Path) -> np.ndarray:
    """The vertices of an OBJ file, whatever its faces (quads and n-gons allowed)."""
    verts = [ln.split()[1:4] for ln in open(path, errors="replace") if ln.startswith("v ")]
    try:
        return np.asarray(verts, dtype=np.float64).reshape(-1, 3)
    except ValueError as e:
        raise ValueError(f"{path}: malformed vertex line ({e})") from e


def mesh_bytes(vertices: np.ndarray, faces: np.ndarray, file_type: str, skeleton=None) -> bytes:
    """A mesh encoded as one of MESH_FORMATS (trimesh's exporters), vertex order kept.

    Vertices in metres, Z up; a GLB is written Y-up (glTF's convention) with vertex normals and a plain
    skin-tone material, rigged when given a :class:`jaxbody.data.gltf.Skeleton`, and read back Z-up by
    :func:`load_mesh` (a rigged one as its bound mesh, the rest pose, whatever pose its joints hold).
    """
    if file_type not in MESH_FORMATS:
        raise ValueError(f"cannot write a {file_type!r} mesh: use one of {', '.join(MESH_FORMATS)}")
    if skeleton is not None and file_type != "glb":
        raise ValueError(f"a skeleton is written in a GLB only, not a {file_type.upper()}")
    vertices = np.asarray(vertices, dtype=np.float64)
    if not np.isfinite(vertices).all():
        bad = int(np.sum(~np.isfinite(vertices).all(axis=-1))) if vertices.ndim == 2 else "some"
        raise ValueError(f"the mesh has {bad} vertices that are not finite numbers (NaN or infinite): nothing "
                         "was written")
    if file_type == "obj":  # the common case, written here: trimesh's import is 0.3 s of a one-body command
        return _obj_text(vertices, np.asarray(faces)).encode()
    if _too_coarse(vertices):  # float32 would lose millimetres this far out
        if file_type == "ply":
            return _ply_doubles(vertices, np.asarray(faces))
        if file_type in _SINGLE:
            article = "an" if file_type == "stl" else "a"
            raise ValueError(f"{article} {file_type.upper()} file stores float32 coordinates, "
                             f"{1000 * _spacing(vertices):.1f} mm apart {np.max(np.abs(vertices)):.3g} m from the "
                             "origin: write a .obj or .ply (double precision) instead, or move the body near the "
                             "origin")
    if file_type == "glb":  # as viewers expect a glTF: Y-up, vertex normals, a plain material
        from jaxbody.data.gltf import glb_bytes

        return glb_bytes(vertices, faces, skeleton)  # jaxbody's own writer: no trimesh import
    import trimesh

    mesh = trimesh.Trimesh(vertices, np.asarray(faces), process=False)
    data = mesh.export(file_type=file_type)
    return data if isinstance(data, bytes) else data.encode()


def _obj_text(vertices: np.ndarray, faces: np.ndarray) -> str:
    """An OBJ file's text as trimesh writes one (8 decimals, 1-based triangle corners), in vertex order."""
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"a mesh is (V, 3) vertices and (F, 3) triangles, got {vertices.shape} and {faces.shape}")
    return ("# jaxbody (metres, Z up)\n" + ("v %.8f %.8f %.8f\n" * len(vertices)) % tuple(vertices.ravel())
            + ("f %d %d %d\n" * len(faces)) % tuple((faces.astype(np.int64) + 1).ravel()))


def _ply_doubles(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """A binary PLY with float64 coordinates (trimesh's exporter writes float32)."""
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(vertices)}\nproperty double x\n"
            f"property double y\nproperty double z\nelement face {len(faces)}\n"
            "property list uchar int vertex_indices\nend_header\n")
    rows = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rows["n"], rows["i"] = 3, faces
    return head.encode() + np.asarray(vertices, "<f8").tobytes() + rows.tobytes()


def save_mesh(path: str | Path, vertices: np.ndarray, faces: np.ndarray) -> Path:
    """Write a mesh (format from the suffix: .obj, .ply, .glb, .stl, .off), atomically. Returns the path."""
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in MESH_FORMATS:
        raise ValueError(f"cannot write {path.name}: use a .obj, .ply, .glb, .stl or .off file name")
    return atomic_write_bytes(path, mesh_bytes(vertices, faces, fmt))


def read_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Deprecated: :func:`load_mesh` (kept one release)."""
    warnings.warn("read_mesh is deprecated: use load_mesh", DeprecationWarning, stacklevel=2)
    return load_mesh(path)


def write_mesh(path: str | Path, vertices: np.ndarray, faces: np.ndarray) -> Path:
    """Deprecated: :func:`save_mesh` (kept one release)."""
    warnings.warn("write_mesh is deprecated: use save_mesh", DeprecationWarning, stacklevel=2)
    return save_mesh(path, vertices, faces)
