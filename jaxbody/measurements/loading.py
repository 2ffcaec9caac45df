"""Loading a measurement definition by name or path: the shipped Anny one, a saved one, or the release's file."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from jaxbody.measurements.control_points import read_control_points
from jaxbody.measurements.definition import MeasurementDefinition, read_definition

__all__ = ["load_definition", "shipped_definition_path"]


#: The shipped Anny definitions' files, by sex: each carried from the release's mean mesh of that sex
#: (tools/derive_anny_definition.py). ``anny.npz`` kept its name from when only the female one existed.
SHIPPED = {"female": "anny", "male": "anny_male"}


def shipped_definition_path(name: str = "anny") -> Path:
    """The path of a definition shipped inside the package (package data): ``"anny"`` (female) or ``"anny_male"``."""
    return Path(str(resources.files("jaxbody.measurements") / f"{name}.npz"))


def load_definition(name_or_path: str | Path = "anny", mesh: tuple | None = None, *,
                    sex: str = "female") -> MeasurementDefinition:
    """Load a measurement definition.

    Args:
        name_or_path: ``"anny"`` for the shipped Anny-topology definition of
            ``sex``, a path to a saved definition (.npz), or a path to a
            SPRING-release control-point file (``body_control_points.txt``).
        mesh: ``(vertices, faces)`` of a body of the topology (metres), needed
            for a control-point file only: the file names vertices, and the
            weight needs the faces.
        sex: ``"female"`` or ``"male"``, for ``"anny"`` only: the release's
            control points were carried onto Anny from its mean mesh of each
            sex, and the two read the same body differently (by centimetres
            on the paths through the crotch and around the chest,
            ``docs/definition_transfer.md``): measure a body with its own sex's.
    """
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise TypeError(f"a definition is 'anny' or a file path (str or Path), got {type(name_or_path).__name__}")
    if sex not in SHIPPED:
        raise ValueError(f"sex must be 'female' or 'male', got {sex!r}")
    if str(name_or_path) == "anny":
        return read_definition(shipped_definition_path(SHIPPED[sex]))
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
