"""Loading a measurement definition by name or path: the shipped Anny one, a saved one, or the release's file."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from jaxbody.measurements.control_points import read_control_points
from jaxbody.measurements.definition import MeasurementDefinition, read_definition

__all__ = ["load_definition", "shipped_definition_path"]


def shipped_definition_path(name: str = "anny") -> Path:
    """The path of a definition shipped inside the package (package data)."""
    return Path(str(resources.files("jaxbody.measurements") / f"{name}.npz"))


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
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise TypeError(f"a definition is 'anny' or a file path (str or Path), got {type(name_or_path).__name__}")
    if str(name_or_path) == "anny":
        return read_definition(shipped_definition_path("anny"))
    path = Path(name_or_path)
    if not path.exists():
        raise FileNotFoundError(f"no measurement definition at {path}: pass 'anny' or the path of a definition file")
    if path.suffix == ".npz":
        return read_definition(path)
    if mesh is None:
        raise ValueError(f"{path} is a control-point file: it needs the mesh it is measured on, "
                         "load_definition(path, mesh=(vertices, faces))")
    vertices, faces = mesh
    return read_control_points(path, faces, vertices)
