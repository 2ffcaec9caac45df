"""The 16 rigid body parts of SPRING (Yang et al. 2014), and the baseline bound to them.

The SPRING baseline cuts the body into 16 parts, each bound to the
measurements that concern it; as the Zeng, Fu and Chao release builds it,
each facet gets the **union** of the bindings of its three vertices' parts
(:func:`union_masks`) and is regressed on those measurements only. The
bindings shipped in ``configs/spring_parts.toml`` are the release's (derived
from its part table by ``tools/derive_release_bindings.py``). The same
labelling, one part per facet by majority (:func:`facet_parts`), gives the
inverse fit its arms (:mod:`jaxbody.deformation.articulation`). Vertex parts
come from Anny's skinning weights or from the release's vertex colouring.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

import numpy as np

from jaxbody.measurements.names import MEASUREMENT_NAMES

__all__ = ["part_config", "anny_vertex_parts", "spring_vertex_parts", "facet_parts", "anny_facet_parts",
           "spring_facet_parts", "binding_table", "union_masks", "PART_NAMES", "N_PARTS"]

PART_NAMES = ("head", "chest", "abdomen", "hip", "upper_arm", "forearm", "hand", "thigh", "calf", "foot")
N_PARTS = 16


def part_config(path: str | Path | None = None) -> dict:
    """The SPRING part table: a TOML file, or (default) the shipped ``configs/spring_parts.toml``."""
    path = Path(path) if path else Path(str(resources.files("jaxbody.configs") / "spring_parts.toml"))
    if not path.exists():
        raise FileNotFoundError(f"no SPRING part table at {path}")
    try:
        with open(path, "rb") as fh:
            cfg = tomllib.load(fh)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path} is not valid TOML ({e})") from e
    missing = sorted(set(PART_NAMES) - set(cfg.get("parts", {})))
    if missing:
        raise ValueError(f"{path}: no binding for the parts {missing}")
    for name, part in cfg["parts"].items():
        bad = sorted(set(part["measurements"]) - set(MEASUREMENT_NAMES))
        if bad:
            raise ValueError(f"{path}: part {name!r} binds unknown measurements {bad}")
    return cfg


def facet_parts(vertex_part: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) one part per facet: the majority of its three corners' parts (the first corner on a three-way tie)."""
    p = np.asarray(vertex_part)[np.asarray(faces)]
    return np.where(p[:, 1] == p[:, 2], p[:, 1], p[:, 0])


def anny_vertex_parts(bone_labels, vertex_bone_indices, vertex_bone_weights, cfg=None) -> np.ndarray:
    """(V,) part index (into PART_NAMES x side: 16 parts) of each Anny vertex: its most-weighted bone's part."""
    cfg = cfg or part_config()
    bone_part = np.full(len(bone_labels), -1)
    for b, label in enumerate(bone_labels):
        base, _, side = label.partition(".")
        for kind, prefixes in cfg["anny_bones"].items():
            if label in prefixes or any(base.startswith(p) for p in prefixes if "." not in p):
                bone_part[b] = _part_index(kind, side)
                break
    if (bone_part < 0).any():
        missing = [bone_labels[i] for i in np.nonzero(bone_part < 0)[0]]
        raise ValueError(f"bones without a part in the config: {missing}")
    dominant = np.asarray(vertex_bone_indices)[np.arange(len(vertex_bone_indices)),
                                               np.argmax(np.asarray(vertex_bone_weights), axis=1)]
    return bone_part[dominant]


def anny_facet_parts(faces, bone_labels, vertex_bone_indices, vertex_bone_weights, cfg=None) -> np.ndarray:
    """(F,) part index of each Anny facet (majority of its corners), from skinning weights."""
    return facet_parts(anny_vertex_parts(bone_labels, vertex_bone_indices, vertex_bone_weights, cfg), faces)


def spring_vertex_parts(body_part_obj: str | Path, cfg=None) -> np.ndarray:
    """(V,) part index of each SPRING vertex, from the vertex colours of the release's body_part.obj.

    The two colours of a limb kind are its two sides; the one lying at +x (the mean of its vertices) is the
    left, as on Anny (the release's file order does not say: its calves come in the other order than its thighs).
    """
    cfg = cfg or part_config()
    colours, x = [], []
    with open(body_part_obj) as fh:
        for line in fh:
            if line.startswith("v "):
                fields = line.split()
                colours.append(" ".join(fields[4:7]))
                x.append(float(fields[1]))
    colours, x = np.asarray(colours), np.asarray(x)
    unknown = sorted(set(colours.tolist()) - set(cfg["spring_colours"]))
    if unknown:
        raise ValueError(f"{body_part_obj}: colour {unknown[0]!r} is not in the part table")
    vertex_part = np.empty(len(colours), np.int64)
    for kind in dict.fromkeys(cfg["spring_colours"].values()):
        sides = [c for c, k in cfg["spring_colours"].items() if k == kind and (colours == c).any()]
        sides.sort(key=lambda c: -x[colours == c].mean())  # +x first: the left
        for key, c in enumerate(sides):
            vertex_part[colours == c] = _part_index(kind, "L" if key == 0 else "R")
    return vertex_part


def spring_facet_parts(body_part_obj: str | Path, faces, cfg=None) -> np.ndarray:
    """(F,) part index of each SPRING facet (majority of its corners), from body_part.obj."""
    return facet_parts(spring_vertex_parts(body_part_obj, cfg), faces)


def _part_index(kind: str, side: str) -> int:
    k = PART_NAMES.index(kind)
    if k < 4:  # head, chest, abdomen, hip: one part each
        return k
    return 4 + 2 * (k - 4) + (side == "R")


def binding_table(cfg=None) -> np.ndarray:
    """(16, 19) bool: the measurements bound to each part (both sides of a limb share one binding)."""
    cfg = cfg or part_config()
    table = np.zeros((N_PARTS, len(MEASUREMENT_NAMES)), bool)
    for p in range(N_PARTS):
        kind = PART_NAMES[p] if p < 4 else PART_NAMES[4 + (p - 4) // 2]
        for m in cfg["parts"][kind]["measurements"]:
            table[p, MEASUREMENT_NAMES.index(m)] = True
    return table


def union_masks(vertex_part: np.ndarray, faces: np.ndarray, table: np.ndarray | None = None) -> np.ndarray:
    """(F, 19) bool: each facet bound to the union of its three vertices' parts' bindings (the release's rule)."""
    table = binding_table() if table is None else np.asarray(table, bool)
    corners = table[np.asarray(vertex_part)[np.asarray(faces)]]  # (F, 3, 19)
    return corners.any(axis=1)
