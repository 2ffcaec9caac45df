"""A population of registered body meshes: :class:`BodyDataset`.

All bodies share one triangle topology, so vertex i is the same anatomical
point on every body. Vertices are float32 metres, Z up, each body placed with
its feet at z = 0 and its bounding box centred on x = y = 0.

On disk a dataset is one ``.npz`` file whose header carries a SHA-256 of the
array contents: a truncated, corrupt or edited file is refused on load.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np
from jaxtyping import Float, Int

from jaxbody.mesh_io import atomic_write_bytes

__all__ = ["BodyDataset", "place_on_floor", "load_dataset", "FORMAT_VERSION"]

FORMAT_VERSION = 1
SEXES = ("female", "male")


def place_on_floor(vertices: Float[np.ndarray, "*N V 3"]) -> np.ndarray:
    """Translate bodies so that min z = 0 and the x-y bounding box is centred at 0."""
    v = np.asarray(vertices, dtype=np.float32)
    lo, hi = v.min(axis=-2, keepdims=True), v.max(axis=-2, keepdims=True)
    shift = np.concatenate([(lo[..., :2] + hi[..., :2]) / 2, lo[..., 2:]], axis=-1)
    return v - shift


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

    @property
    def content_hash(self) -> str:
        """SHA-256 of the arrays and provenance (what the model file records)."""
        return _hash(self._arrays(), self.provenance)

    def save(self, path: str | Path) -> Path:
        """Write the dataset to one .npz file, atomically. Returns the path."""
        path = Path(path)
        if path.suffix != ".npz":
            raise ValueError(f"dataset files end in .npz, got {path.name}")
        arrays = self._arrays()
        header = dict(
            format="jaxbody.BodyDataset",
            format_version=FORMAT_VERSION,
            sha256=_hash(arrays, self.provenance),
            provenance=self.provenance,
            shapes={k: list(v.shape) for k, v in arrays.items()},
        )
        buf = io.BytesIO()
        np.savez(buf, header=np.array(json.dumps(header)), **arrays)
        atomic_write_bytes(path, buf.getvalue())
        return path

    @staticmethod
    def load(path: str | Path) -> "BodyDataset":
        return load_dataset(path)


def _hash(arrays: dict[str, np.ndarray], provenance: dict) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k])
        h.update(k.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    h.update(json.dumps(provenance, sort_keys=True).encode())
    return h.hexdigest()


def load_dataset(path: str | Path) -> BodyDataset:
    """Load a dataset written by :meth:`BodyDataset.save`, verifying its hash.

    Raises:
        FileNotFoundError: no file at path.
        ValueError: the file is truncated or corrupt, not a jaxbody dataset, of
            another format version, or its contents do not match its hash.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no dataset file at {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            if "header" not in z.files:
                raise ValueError("it has no jaxbody header")
            header = json.loads(str(z["header"]))
            arrays = {k: z[k] for k in z.files if k != "header"}
    except (zipfile.BadZipFile, EOFError, OSError, KeyError, zlib.error) as e:
        raise ValueError(f"{path} is truncated or corrupt ({type(e).__name__}: {e}); write it again") from e
    except ValueError as e:
        raise ValueError(f"{path} is not a jaxbody dataset: {e}") from e
    if header.get("format") != "jaxbody.BodyDataset":
        raise ValueError(f"{path} is not a jaxbody dataset (format {header.get('format')!r})")
    if header.get("format_version") != FORMAT_VERSION:
        raise ValueError(
            f"{path} has dataset format version {header.get('format_version')}, this jaxbody reads "
            f"version {FORMAT_VERSION}: regenerate it with this version"
        )
    missing = {"vertices", "faces", "sex", "ids"} - set(arrays)
    if missing:
        raise ValueError(f"{path} is missing arrays {sorted(missing)}")
    digest = _hash(arrays, header["provenance"])
    if digest != header.get("sha256"):
        raise ValueError(
            f"{path} does not match its content hash (expected {header.get('sha256', '')[:12]}..., "
            f"got {digest[:12]}...): the file was modified or damaged"
        )
    return BodyDataset(
        vertices=arrays["vertices"],
        faces=arrays["faces"],
        sex=arrays["sex"],
        ids=arrays["ids"],
        provenance=header["provenance"],
        parameters=arrays.get("parameters"),
    )
