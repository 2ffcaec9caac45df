"""SPRING-format data: folders of registered meshes.

The SPRING bodies (Yang et al. 2014) are licence-gated: users download them,
jaxbody never ships them. This module reads what such a download unpacks to:
``female/*.obj`` and ``male/*.obj``, or one flat folder of OBJ files sharing
one topology. (The release's control-point measurement file is read by
:mod:`jaxbody.measurements.control_points`.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxbody.data.dataset import BodyDataset
from jaxbody.data.mesh_graph import place_on_floor
from jaxbody.data.mesh_io import read_obj

__all__ = ["load_spring_folder"]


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
