"""The model file: one trained :class:`~jaxbody.online.body_model.BodyModel` per file, versioned and checksummed.

A model file is a jaxbody container (:mod:`jaxbody.data.container`): the
model's arrays, each method's W, Q0 and collapsed basis, the measurement
definition's arrays, and a header with the sex, the methods, the training
config and the definition's fields; the checksum covers header and arrays.
Every field is checked for type, shape and finiteness on load, and each
failure is the same :class:`jaxbody.errors.FileFormatError`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from jaxbody.data.container import read_container, write_container
from jaxbody.errors import FileFormatError
from jaxbody.measurements.definition import ARRAY_FIELDS, definition_from_arrays, definition_header
from jaxbody.measurements.names import MEASUREMENT_NAMES, N_MEASUREMENTS
from jaxbody.measurements.real_people import real_statistics
from jaxbody.online.body_model import BodyModel
from jaxbody.online.imputer import imputer_for
from jaxbody.online.maps import METHODS, MethodMaps

__all__ = ["save_model", "read_model", "load_model", "cache_dir", "default_model_path", "FORMAT_VERSION"]

FORMAT = "jaxbody.BodyModel"
FORMAT_VERSION = 5  # 2: residual_modes; 3: arm shares, shoulder rings; 4: checksum covers the header; 5: local_all
_ARRAYS = ("template", "faces", "masks", "spring_masks", "feature_mean", "feature_std", "train_measurements",
           "test_measurements", "test_ids", "residual_modes", "arm_shares", "shoulder_rings")
_METHOD_FIELDS = ("w", "q0", "basis")
_REMEDY = "train it again with `jaxbody train`"


def save_model(model: BodyModel, path: str | Path) -> Path:
    """Write the model atomically as one .npz container (header and arrays under one checksum)."""
    arrays: dict[str, np.ndarray] = {k: np.asarray(getattr(model, k)) for k in _ARRAYS if k != "test_ids"}
    arrays["test_ids"] = np.asarray(model.test_ids, dtype=str)
    for name, mm in model.methods.items():
        for field in _METHOD_FIELDS:
            arrays[f"{name}.{field}"] = np.asarray(getattr(mm, field))
    for field in ARRAY_FIELDS:
        arrays[f"definition.{field}"] = np.asarray(getattr(model.definition, field))
    header = dict(sex=model.sex, methods=list(model.methods), config=json.loads(model.config_json),
                  dataset_hash=model.dataset_hash, measurement_names=list(MEASUREMENT_NAMES),
                  definition=definition_header(model.definition))
    write_container(path, FORMAT, FORMAT_VERSION, header, arrays)
    return Path(path)


def _check_arrays(path, header, arrays) -> None:
    """Types, shapes and finiteness of every field; one FileFormatError for the first that is wrong."""
    def refuse(what):
        return FileFormatError(f"{path}: {what}: {_REMEDY}")

    if header.get("sex") not in ("female", "male"):
        raise refuse(f"sex must be 'female' or 'male', got {header.get('sex')!r}")
    if header.get("measurement_names") != list(MEASUREMENT_NAMES):
        raise refuse("its measurement names are not jaxbody's 19, in order")
    methods = header.get("methods")
    if not isinstance(methods, list) or not methods or any(m not in METHODS for m in methods):
        raise refuse(f"methods must be a non-empty list from {METHODS}, got {methods!r}")
    for key in ("config", "definition"):
        if not isinstance(header.get(key), dict):
            raise refuse(f"the header's {key!r} must be a JSON object")
    if not isinstance(header.get("dataset_hash"), str):
        raise refuse("the header has no dataset_hash")
    need = (set(_ARRAYS) | {f"{m}.{f}" for m in methods for f in _METHOD_FIELDS}
            | {f"definition.{f}" for f in ARRAY_FIELDS})
    missing = sorted(need - set(arrays))
    if missing:
        raise refuse(f"missing arrays {missing[:5]}")
    template, faces = arrays["template"], arrays["faces"]
    if template.ndim != 2 or template.shape[1] != 3:
        raise refuse(f"template must be (V, 3), got {template.shape}")
    v = template.shape[0]
    if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer) or (
            faces.size and (faces.min() < 0 or faces.max() >= v)):
        raise refuse("faces must be (F, 3) integer indices of the template's vertices")
    f = faces.shape[0]
    n_train = len(arrays["train_measurements"])
    shapes = {"masks": (f, N_MEASUREMENTS), "spring_masks": (f, N_MEASUREMENTS), "feature_mean": (N_MEASUREMENTS,),
              "feature_std": (N_MEASUREMENTS,), "train_measurements": (n_train, N_MEASUREMENTS),
              "arm_shares": (2, v), "shoulder_rings": (2, v)}
    k = arrays["residual_modes"].shape[0] if arrays["residual_modes"].ndim == 3 else -1
    shapes["residual_modes"] = (k, v, 3)
    shapes["test_measurements"] = (len(arrays["test_ids"]), N_MEASUREMENTS)
    for m in methods:
        d = arrays[f"{m}.w"].shape[1] if arrays[f"{m}.w"].ndim == 3 else -1
        shapes.update({f"{m}.w": (f, d, 9), f"{m}.q0": (f, 9), f"{m}.basis": (v, 3, d + 1)})
    for name, shape in shapes.items():
        a = arrays[name]
        if a.shape != shape:
            raise refuse(f"{name} has shape {a.shape}, expected {shape}")
        kind = "b" if name.endswith("masks") else "f"
        if a.dtype.kind != kind:
            raise refuse(f"{name} holds {a.dtype} values, expected {'booleans' if kind == 'b' else 'floats'}")
        if kind == "f" and not np.isfinite(a).all():
            raise refuse(f"{name} holds NaN or infinite values")
    if template.dtype.kind != "f" or not np.isfinite(template).all():
        raise refuse("template must hold finite floats (metres)")
    if arrays["test_ids"].dtype.kind != "U":
        raise refuse("test_ids must be strings")
    _check_sex(header["sex"], arrays["train_measurements"], refuse)
    if not (arrays["feature_std"] > 0).all():
        raise refuse("feature_std must be positive")


def _check_sex(sex, train, refuse) -> None:
    """The training bodies must be of the header's sex: nearer real people of that sex than of the other."""
    if len(train) == 0:
        return
    mean = np.asarray(train, np.float64).mean(0)
    gap = {s: float(np.mean(np.abs(mean - st.mean) / st.std)) for s, st in
           ((s, real_statistics(s)) for s in ("female", "male"))}
    other = "male" if sex == "female" else "female"
    if gap[other] < gap[sex]:
        raise refuse(f"its header says {sex}, but its training bodies are {other} ones")


def read_model(path: str | Path) -> BodyModel:
    """Load a model file, checking its kind, format version, checksum and every field.

    Raises:
        FileNotFoundError: no file at path.
        FileFormatError: anything wrong with the file (one message, with the remedy).
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no model file at {path}: train one with `jaxbody train`")
    header, arrays = read_container(path, FORMAT, FORMAT_VERSION, remedy=_REMEDY)
    _check_arrays(path, header, arrays)
    try:
        definition = definition_from_arrays(header["definition"], {f: arrays[f"definition.{f}"] for f in ARRAY_FIELDS})
        if definition.n_vertices != len(arrays["template"]):
            raise ValueError(f"the definition is for {definition.n_vertices} vertices, the template has "
                             f"{len(arrays['template'])}")
        methods = {m: MethodMaps.of(*(arrays[f"{m}.{f}"] for f in _METHOD_FIELDS), arrays["template"])
                   for m in header["methods"]}
        imputer = imputer_for(header["config"], header["sex"], arrays["train_measurements"])
    except (KeyError, TypeError, ValueError) as e:
        raise FileFormatError(f"{path}: {e}: {_REMEDY}") from e
    return BodyModel(
        template=jnp.asarray(arrays["template"]), faces=jnp.asarray(arrays["faces"]),
        masks=jnp.asarray(arrays["masks"]), spring_masks=jnp.asarray(arrays["spring_masks"]), methods=methods,
        feature_mean=jnp.asarray(arrays["feature_mean"]), feature_std=jnp.asarray(arrays["feature_std"]),
        train_measurements=jnp.asarray(arrays["train_measurements"]), imputer=imputer,
        test_measurements=jnp.asarray(arrays["test_measurements"]),
        residual_modes=jnp.asarray(arrays["residual_modes"]), arm_shares=jnp.asarray(arrays["arm_shares"]),
        shoulder_rings=jnp.asarray(arrays["shoulder_rings"]), test_ids=tuple(arrays["test_ids"].tolist()),
        definition=definition, sex=header["sex"], config_json=json.dumps(header["config"]),
        dataset_hash=header["dataset_hash"],
    )


def cache_dir() -> Path:
    """Where the default models live: ``~/.cache/jaxbody``, or the JAXBODY_CACHE variable."""
    return Path(os.environ.get("JAXBODY_CACHE", Path.home() / ".cache" / "jaxbody"))


def default_model_path(sex: str) -> Path:
    return cache_dir() / f"model-{sex}.npz"


def load_model(path: str | Path | None = None, sex: str | None = None) -> BodyModel:
    """Load a trained model; with no path, the default one of that sex (female if none) in the cache.

    The cache is ``~/.cache/jaxbody`` (override with the JAXBODY_CACHE variable);
    ``jaxbody train`` (or ``jaxbody demo``) fills it.
    """
    if sex not in (None, "female", "male"):
        raise ValueError(f"sex must be 'female' or 'male', got {sex!r}")
    if path is not None and not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path must be a file path (str or Path), got {type(path).__name__}")
    if path is None:
        sex = sex or "female"
        path = default_model_path(sex)
        if not path.exists():
            raise FileNotFoundError(f"no default {sex} model at {path}: run `jaxbody train` (or `jaxbody demo`) first")
    model = read_model(path)
    if sex is not None and model.sex != sex:
        raise ValueError(f"{path} is a {model.sex} model, not {sex}")
    return model
