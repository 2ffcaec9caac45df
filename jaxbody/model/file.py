"""The model file: one trained :class:`~jaxbody.model.body_model.BodyModel` per file, versioned and checksummed.

A model file is a jaxbody container (:mod:`jaxbody.data.container`) holding
everything the model answers with: its arrays, each method's W, Q0, collapsed
basis and measure basis, the measurement definition's arrays, the Imputer's
statistics (mean, std, Gram matrix, row count) and the plausible range, and a
header with the sex, the methods, the training config and the definition's
fields; the checksum covers header and arrays. Loading reads no other file:
the same model file answers the same on every installation. Every field is
checked for type, shape and finiteness on load, and each failure is the same
:class:`jaxbody.errors.FileFormatError`.
"""

from __future__ import annotations

import json
import os
from importlib import resources
from pathlib import Path

import numpy as np

from jaxbody.data.container import read_container, write_container
from jaxbody.errors import FileFormatError
from jaxbody.measurements.definition import ARRAY_FIELDS, DENSITY_RANGE, definition_from_arrays, definition_header
from jaxbody.measurements.names import MEASUREMENT_NAMES, N_MEASUREMENTS
from jaxbody.model.body_model import BodyModel, assemble
from jaxbody.model.compact import COMPACT_METHODS, compact_arrays
from jaxbody.model.imputer import Imputer
from jaxbody.model.maps import METHODS, MethodMaps
from jaxbody.model.measure_basis import build_measure_basis
from jaxbody.precision import device_array

__all__ = ["save_model", "load_model", "read_model", "cache_dir", "default_model_path", "shipped_model_path",
           "model_path", "FORMAT_VERSION",
           "REFERENCE_MEANS"]

FORMAT = "jaxbody.BodyModel"
# 2: residual_modes; 3: arm shares, shoulder rings; 4: checksum covers the header; 5: local_all; 6: self-contained
# (the Imputer's statistics, the plausible range, each method's measure basis, the smooth modes, local fields);
# 7: leg shares, hip rings
FORMAT_VERSION = 7
_ARRAYS = ("template", "faces", "masks", "spring_masks", "feature_mean", "feature_std", "train_measurements",
           "test_measurements", "test_ids", "residual_modes", "smooth_modes", "local_fields", "arm_shares",
           "shoulder_rings", "leg_shares", "hip_rings",
           "plausible_low", "plausible_high", "imputer.mean", "imputer.std", "imputer.gram")
_METHOD_FIELDS = ("w", "q0", "basis", "volume")  # volume: the measure basis's cubic form (the rest is derived)
_REMEDY = "train it again with `jaxbody train`"
#: Real people's mean measurements (mm, kg; the SPRING release's CAESAR-derived tables, MIT, (c) 2019 Yanhong
#: Zeng, rounded): a model file's training bodies must be nearer those of its header's sex. Kept here so that
#: loading a model reads no other file; tests/test_model_file.py checks them against the shipped statistics.
REFERENCE_MEANS = {
    "female": (70, 1632, 348, 992, 901, 1029, 778, 784, 355, 763, 842, 1100, 1047, 568, 353, 168, 1209, 387, 661),
    "male": (85, 1753, 417, 1074, 997, 1035, 862, 810, 405, 841, 971, 1133, 1226, 625, 387, 187, 1276, 412, 652),
}


def save_model(model: BodyModel, path: str | Path, *, compact: bool = False) -> Path:
    """Write the model atomically as one .npz container (header and arrays under one checksum).

    compact: write the compact file (:mod:`jaxbody.model.compact`): the default method and RFE-local only,
    without per-facet maps, float16 where that stays within 0.1 mm, compressed (what ships in the package).
    """
    arrays: dict[str, np.ndarray] = {k: np.asarray(getattr(model, k)) for k in _ARRAYS
                                     if k != "test_ids" and not k.startswith("imputer.")}
    arrays["test_ids"] = np.asarray(model.test_ids, dtype=str)
    for field in ("mean", "std", "gram"):
        arrays[f"imputer.{field}"] = np.asarray(getattr(model.imputer, field), np.float64)
    for name, mm in model.methods.items():
        for field in ("w", "q0", "basis"):
            arrays[f"{name}.{field}"] = np.asarray(getattr(mm, field))
        arrays[f"{name}.volume"] = np.asarray(model.measure_bases[name].volume)
    for field in ARRAY_FIELDS:
        arrays[f"definition.{field}"] = np.asarray(getattr(model.definition, field))
    header = dict(sex=model.sex, methods=list(model.methods), config=json.loads(model.config_json),
                  dataset_hash=model.dataset_hash, measurement_names=list(MEASUREMENT_NAMES),
                  definition=definition_header(model.definition), imputer_n=int(model.imputer.n),
                  plausible_source=model.plausible_source, compact=bool(compact),
                  template_weight_kg=_template_weight(np.asarray(model.template),
                                                      np.asarray(model.definition.volume_faces),
                                                      model.definition.density))
    if compact:
        kept = tuple(m for m in COMPACT_METHODS if m in model.methods)
        if not kept:
            raise ValueError(f"a compact model keeps {COMPACT_METHODS}; this model has {tuple(model.methods)}")
        arrays, errors = compact_arrays(arrays, kept)
        header.update(methods=list(kept), float16_error_m={k: v for k, v in errors.items() if v})
    write_container(path, FORMAT, FORMAT_VERSION, header, arrays, compress=bool(compact))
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
    if not isinstance(header.get("plausible_source"), str):
        raise refuse("the header does not say what its plausible range is")
    if not isinstance(header.get("imputer_n"), int) or header["imputer_n"] < N_MEASUREMENTS + 2:
        raise refuse(f"the header's imputer_n must be a whole number of rows >= {N_MEASUREMENTS + 2}")
    compact = header.get("compact", False)
    if not isinstance(compact, bool):
        raise refuse("the header's 'compact' must be true or false")
    fields = tuple(f for f in _METHOD_FIELDS if not (compact and f in ("w", "q0")))  # compact: no per-facet maps
    need = (set(_ARRAYS) | {f"{m}.{f}" for m in methods for f in fields} | {f"definition.{f}" for f in ARRAY_FIELDS})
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
              "arm_shares": (2, v), "shoulder_rings": (2, v), "leg_shares": (2, v), "hip_rings": (2, v),
              "plausible_low": (N_MEASUREMENTS,),
              "plausible_high": (N_MEASUREMENTS,), "imputer.mean": (N_MEASUREMENTS,),
              "imputer.std": (N_MEASUREMENTS,), "imputer.gram": (N_MEASUREMENTS + 1, N_MEASUREMENTS + 1)}
    shapes["local_fields"] = (N_MEASUREMENTS, v, 3)
    shapes["smooth_modes"] = (v, arrays["smooth_modes"].shape[1] if arrays["smooth_modes"].ndim == 2 else -1)
    k = arrays["residual_modes"].shape[0] if arrays["residual_modes"].ndim == 3 else -1
    shapes["residual_modes"] = (k, v, 3)
    shapes["test_measurements"] = (len(arrays["test_ids"]), N_MEASUREMENTS)
    for m in methods:
        d = arrays[f"{m}.basis"].shape[2] - 1 if arrays[f"{m}.basis"].ndim == 3 else -1
        if not compact:
            shapes.update({f"{m}.w": (f, d, 9), f"{m}.q0": (f, 9)})
        shapes.update({f"{m}.basis": (v, 3, d + 1),
                       f"{m}.volume": (d + 1,) * 3})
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
    _check_consistent(header, arrays, refuse)
    if not (arrays["feature_std"] > 0).all() or not (arrays["imputer.std"] > 0).all():
        raise refuse("feature_std and imputer.std must be positive")
    if not (arrays["plausible_low"] < arrays["plausible_high"]).all():
        raise refuse("plausible_low must lie below plausible_high")


def _template_weight(template: np.ndarray, volume_faces: np.ndarray, density: float) -> float:
    """kg: the template's enclosed volume on the definition's faces times its density (numpy, float64)."""
    t, f = np.asarray(template, np.float64), np.asarray(volume_faces, np.int64)
    return float(abs(np.einsum("ij,ij->i", t[f[:, 0]], np.cross(t[f[:, 1]], t[f[:, 2]])).sum() / 6.0) * density)


def _check_consistent(header, arrays, refuse) -> None:
    """Fields that must agree with each other, so that a well-formed lie (one field changed, the checksum
    recomputed) is refused: the Imputer's Gram matrix holds its row count (the intercept's sum, and each
    standardized column's sum of squares), and the definition's density gives the template the weight the
    header recorded when the model was written."""
    n, gram = header["imputer_n"], arrays["imputer.gram"]
    if not np.allclose(np.append(np.diag(gram)[:N_MEASUREMENTS], gram[-1, -1]), n, rtol=1e-6):
        raise refuse(f"the Imputer's statistics are not of {n} rows (imputer_n and imputer.gram disagree)")
    recorded, density = header.get("template_weight_kg"), header["definition"].get("density")
    if not isinstance(recorded, float) or not recorded > 0:
        raise refuse("the header does not record the template's weight (template_weight_kg)")
    if not isinstance(density, (int, float)) or isinstance(density, bool) or not (
            DENSITY_RANGE[0] <= density <= DENSITY_RANGE[1]):
        return  # the definition's own check refuses it, with its message
    f = np.asarray(arrays["definition.volume_faces"])
    if f.ndim == 2 and f.shape[1] == 3 and len(f) and f.min() >= 0 and f.max() < len(arrays["template"]):
        weight = _template_weight(arrays["template"], f, float(density))
        if not abs(weight / recorded - 1.0) <= 1e-6:
            raise refuse(f"its template weighs {weight:.3f} kg by its definition's density, not the "
                         f"{recorded:.3f} kg recorded when it was written: the density is not the model's")


def _check_sex(sex, train, refuse) -> None:
    """The training bodies must be of the header's sex: nearer real people of that sex than of the other."""
    if len(train) == 0:
        return
    mean = np.asarray(train, np.float64).mean(0)
    gap = {s: float(np.mean(np.abs(np.log(mean / np.asarray(ref, np.float64))))) for s, ref in REFERENCE_MEANS.items()}
    other = "male" if sex == "female" else "female"
    if gap[other] < gap[sex]:
        raise refuse(f"its header says {sex}, but its training bodies are {other} ones")


def _load_file(path: str | Path) -> BodyModel:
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
        methods = {m: MethodMaps.of(arrays.get(f"{m}.w"), arrays.get(f"{m}.q0"), arrays[f"{m}.basis"],
                                    arrays["template"]) for m in header["methods"]}
        bases = {m: build_measure_basis(methods[m], definition, arrays[f"{m}.volume"]) for m in header["methods"]}
        imputer = Imputer.from_gram(arrays["imputer.mean"], arrays["imputer.std"], arrays["imputer.gram"],
                                    header["imputer_n"])
    except (KeyError, TypeError, ValueError) as e:
        raise FileFormatError(f"{path}: {e}: {_REMEDY}") from e
    return assemble(
        template=device_array(arrays["template"]), faces=device_array(arrays["faces"]),
        masks=device_array(arrays["masks"]), spring_masks=device_array(arrays["spring_masks"]), methods=methods,
        measure_bases=bases, feature_mean=device_array(arrays["feature_mean"]),
        feature_std=device_array(arrays["feature_std"]), train_measurements=device_array(arrays["train_measurements"]),
        imputer=imputer, plausible_low=np.asarray(arrays["plausible_low"], np.float64),
        plausible_high=np.asarray(arrays["plausible_high"], np.float64),
        plausible_source=header["plausible_source"], test_measurements=device_array(arrays["test_measurements"]),
        residual_modes=device_array(arrays["residual_modes"], np.float32),
        smooth_modes=device_array(arrays["smooth_modes"], np.float32),
        local_fields=device_array(arrays["local_fields"], np.float32),
        arm_shares=device_array(arrays["arm_shares"]), shoulder_rings=device_array(arrays["shoulder_rings"]),
        leg_shares=device_array(arrays["leg_shares"]), hip_rings=device_array(arrays["hip_rings"]),
        test_ids=tuple(arrays["test_ids"].tolist()), definition=definition, sex=header["sex"],
        config_json=json.dumps(header["config"]), dataset_hash=header["dataset_hash"],
    )


def cache_dir() -> Path:
    """Where the default models live: ``~/.cache/jaxbody``, or the JAXBODY_CACHE variable."""
    return Path(os.environ.get("JAXBODY_CACHE", Path.home() / ".cache" / "jaxbody"))


def default_model_path(sex: str) -> Path:
    """Where ``jaxbody train`` writes the default model of a sex: the cache."""
    return cache_dir() / f"model-{sex}.npz"


def shipped_model_path(sex: str) -> Path:
    """The compact default model of a sex that ships in the package (:mod:`jaxbody.model.compact`)."""
    return Path(str(resources.files("jaxbody.model") / f"default-{sex}.npz"))


def model_path(sex: str) -> Path:
    """The default model a user gets: the trained one in the cache, else the compact one the package ships.

    Raises:
        FileNotFoundError: neither is there.
    """
    if sex not in ("female", "male"):
        raise ValueError(f"sex must be 'female' or 'male', got {sex!r}")
    for path in (default_model_path(sex), shipped_model_path(sex)):
        if path.exists():
            return path
    raise FileNotFoundError(f"no default {sex} model: the cache ({default_model_path(sex)}) has none and this "
                            "installation ships none; run `jaxbody train`")


def load_model(path: str | Path | None = None, sex: str | None = None) -> BodyModel:
    """Load a trained model; with no path, the default one of that sex (female if none).

    The default is the full model ``jaxbody train`` writes to the cache (``~/.cache/jaxbody``, or the
    JAXBODY_CACHE variable), else the compact default model that ships in the package
    (:func:`shipped_model_path`: the default method and RFE-local, no per-facet maps).
    """
    if sex not in (None, "female", "male"):
        raise ValueError(f"sex must be 'female' or 'male', got {sex!r}")
    if path is not None and not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path must be a file path (str or Path), got {type(path).__name__}")
    if path is None:
        path = model_path(sex or "female")
    model = _load_file(path)
    if sex is not None and model.sex != sex:
        raise ValueError(f"{path} is a {model.sex} model, not {sex}")
    return model


def read_model(path: str | Path) -> BodyModel:
    """Deprecated: :func:`load_model` (kept one release)."""
    import warnings

    warnings.warn("read_model is deprecated: use load_model", DeprecationWarning, stacklevel=2)
    return load_model(path)
