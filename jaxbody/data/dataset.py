"""A population of registered body meshes: :class:`BodyDataset`.

All bodies share one triangle topology, so vertex i is the same anatomical
point on every body. Vertices are float32 metres, Z up, each body placed with
its feet at z = 0 and its bounding box centred on x = y = 0.

On disk a dataset is one jaxbody container file (:mod:`jaxbody.data.container`):
a truncated, corrupt or edited file is refused on load.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
from jaxtyping import Float, Int

from jaxbody.data.container import digest, read_container, write_container
from jaxbody.errors import FileFormatError

__all__ = ["BodyDataset", "load_dataset", "FORMAT_VERSION", "SEXES"]

FORMAT = "jaxbody.BodyDataset"
FORMAT_VERSION = 2  # 2: the checksum covers the header too (jaxbody.data.container)
SEXES = ("female", "male")


def _validate(vertices, faces, sex, ids) -> None:
    if vertices.ndim != 3 or vertices.shape[-1] != 3:
        raise ValueError(f"vertices must have shape (N, V, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must be triangles of shape (F, 3), got {faces.shape}")
    if faces.size and (faces.min() < 0 or faces.max() >= vertices.shape[1]):
        raise ValueError(f"faces refer to vertices outside 0..{vertices.shape[1] - 1}")
    if not np.all(np.isfinite(vertices)):
        bad = np.unique(np.nonzero(~np.isfinite(vertices))[0])
        raise ValueError(f"vertices contain NaN or inf (bodies {bad[:5].tolist()}...)")
    if len(sex) != len(vertices) or len(ids) != len(vertices):
        raise ValueError(f"sex ({len(sex)}) and ids ({len(ids)}) must have one entry per body ({len(vertices)})")
    bad_sex = sorted(set(sex) - set(SEXES))
    if bad_sex:
        raise ValueError(f"sex must be 'female' or 'male', got {bad_sex}")


@dataclasses.dataclass(frozen=True, eq=False)
class BodyDataset:
    """N registered bodies on one topology.

    Attributes:
        vertices: (N, V, 3) float32, metres, Z up, feet at z = 0, centred in x, y.
        faces: (F, 3) int32 triangles shared by all bodies.
        sex: (N,) "female" or "male".
        ids: (N,) a string id per body (file stem, or synthesis index).
        provenance: where the data came from: source, seed, parameters, ...
        parameters: optional (N, P) float32 generating parameters (e.g. Anny's
            phenotype and local changes), named in provenance["parameter_names"].
    """

    vertices: Float[np.ndarray, "N V 3"]
    faces: Int[np.ndarray, "F 3"]
    sex: np.ndarray
    ids: np.ndarray
    provenance: dict[str, Any]
    parameters: np.ndarray | None = None

    def __post_init__(self):
        object.__setattr__(self, "vertices", np.ascontiguousarray(self.vertices, dtype=np.float32))
        object.__setattr__(self, "faces", np.ascontiguousarray(self.faces, dtype=np.int32))
        object.__setattr__(self, "sex", np.asarray(self.sex, dtype=str))
        object.__setattr__(self, "ids", np.asarray(self.ids, dtype=str))
        if self.parameters is not None:
            object.__setattr__(self, "parameters", np.asarray(self.parameters, dtype=np.float32))
        _validate(self.vertices, self.faces, self.sex, self.ids)

    def __len__(self) -> int:
        return len(self.vertices)

    @property
    def n_vertices(self) -> int:
        return self.vertices.shape[1]

    def select(self, index) -> "BodyDataset":
        """A sub-dataset (by boolean mask or integer indices)."""
        index = np.asarray(index)
        if index.dtype == bool:
            index = np.nonzero(index)[0]
        return dataclasses.replace(
            self,
            vertices=self.vertices[index],
            sex=self.sex[index],
            ids=self.ids[index],
            parameters=None if self.parameters is None else self.parameters[index],
        )

    def of_sex(self, sex: str) -> "BodyDataset":
        if sex not in SEXES:
            raise ValueError(f"sex must be 'female' or 'male', got {sex!r}")
        sub = self.select(self.sex == sex)
        if len(sub) == 0:
            raise ValueError(f"the dataset ({self.provenance.get('source', '?')}) has no {sex} bodies")
        return sub

    def mean_vertices(self) -> np.ndarray:
        """(V, 3) mean body, computed in float64."""
        return self.vertices.mean(axis=0, dtype=np.float64).astype(np.float32)

    # --- Storage ----------------------------------------------------------------
    def _arrays(self) -> dict[str, np.ndarray]:
        arrays = dict(vertices=self.vertices, faces=self.faces, sex=self.sex, ids=self.ids)
        if self.parameters is not None:
            arrays["parameters"] = self.parameters
        return arrays

    def _header(self) -> dict:
        return dict(format=FORMAT, format_version=FORMAT_VERSION, provenance=self.provenance,
                    shapes={k: list(v.shape) for k, v in self._arrays().items()})

    @property
    def content_hash(self) -> str:
        """SHA-256 of the arrays and provenance: the file's checksum, and what a model file records."""
        return digest(self._arrays(), self._header())

    def save(self, path: str | Path) -> Path:
        """Write the dataset to one .npz file, atomically. Returns the path."""
        header = self._header()
        write_container(path, header.pop("format"), header.pop("format_version"), header, self._arrays())
        return Path(path)

    @staticmethod
    def load(path: str | Path) -> "BodyDataset":
        return load_dataset(path)


def load_dataset(path: str | Path) -> BodyDataset:
    """Load a dataset written by :meth:`BodyDataset.save`, verifying its checksum.

    Raises:
        FileNotFoundError: no file at path.
        FileFormatError: the file is truncated or corrupt, not a jaxbody dataset, of
            another format version, its contents do not match its checksum, or
            its arrays do not make a dataset.
    """
    remedy = "synthesize or save it again with this jaxbody (`jaxbody synth`)"
    header, arrays = read_container(path, FORMAT, FORMAT_VERSION, required=("vertices", "faces", "sex", "ids"),
                                    remedy=remedy)
    if not isinstance(header.get("provenance"), dict):
        raise FileFormatError(f"{path} has no provenance in its header: {remedy}")
    try:
        return BodyDataset(vertices=arrays["vertices"], faces=arrays["faces"], sex=arrays["sex"], ids=arrays["ids"],
                           provenance=header["provenance"], parameters=arrays.get("parameters"))
    except (ValueError, TypeError) as e:
        raise FileFormatError(f"{path} does not hold a valid dataset ({e}): {remedy}") from e
