"""The trained model: everything the online stage needs, in one versioned file.

A :class:`BodyModel` holds the template and faces, the measurement definition
and statistics, the training measurements (the Imputer learns from them), the
held-out split, and per method the per-facet affine maps Q(x) = Q0 + x W and
the collapsed vertex basis B: because each method is affine in the
standardized features x and the vertex solve is linear,

    vertices = template + B [x; 1]       (B: (V, 3, D + 1))

with B computed offline by one batched CG over D + 1 right-hand sides. It also
holds the principal modes of what the features leave unexplained
(:mod:`jaxbody.residual`), the shape space of the inverse fit, and the arms'
vertex shares and shoulder rings that let that fit turn the arms
(:mod:`jaxbody.articulation`).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from jaxbody.imputer import Imputer
from jaxbody.measure import MEASUREMENT_NAMES, MeasurementDefinition, _definition_from_arrays
from jaxbody.mesh_io import atomic_write_bytes
from jaxbody.solve import make_solver, right_hand_side, solve_displacements

__all__ = ["BodyModel", "MethodMaps", "collapse", "save_model", "read_model", "load_model", "METHODS",
           "FORMAT_VERSION", "default_model_path"]

FORMAT_VERSION = 3  # 2: residual_modes; 3: arm_shares, shoulder_rings
METHODS = ("rfe", "spring", "global")
_DEF_FIELDS = ("point_vertices", "point_weights", "point_next", "point_measurement", "plane_basis", "volume_faces")


class MethodMaps(eqx.Module):
    """One method's per-facet affine maps and its collapsed basis.

    ``linear`` and ``offset`` are the basis laid out for one matrix product,
    vertices.ravel() = x @ linear + offset, the template folded into the offset;
    ``*_by_axis`` are the same with the x, y, z coordinates in three contiguous
    blocks, where the bounding box (floor placement) is a fast contiguous
    reduction. All are derived from ``basis`` and the template, not stored.
    """

    w: jnp.ndarray  # (F, D, 9)
    q0: jnp.ndarray  # (F, 9)
    basis: jnp.ndarray  # (V, 3, D + 1) displacement from the template per feature, and constant
    linear: jnp.ndarray  # (D, 3V)
    offset: jnp.ndarray  # (3V,)
    linear_by_axis: jnp.ndarray  # (D, 3V), coordinate-major
    offset_by_axis: jnp.ndarray  # (3V,)

    @staticmethod
    def of(w, q0, basis, template) -> "MethodMaps":
        basis = jnp.asarray(basis)
        full = jnp.transpose(basis, (2, 0, 1)).at[-1].add(jnp.asarray(template, basis.dtype))  # (D + 1, V, 3)
        flat = full.reshape(full.shape[0], -1)
        by_axis = jnp.transpose(full, (0, 2, 1)).reshape(full.shape[0], -1)
        return MethodMaps(jnp.asarray(w), jnp.asarray(q0), basis, flat[:-1], flat[-1], by_axis[:-1], by_axis[-1])


class BodyModel(eqx.Module):
    """A trained reshaping model for one sex (a PyTree: jit/vmap-friendly)."""

    template: jnp.ndarray  # (V, 3) metres
    faces: jnp.ndarray  # (F, 3)
    masks: jnp.ndarray  # (F, 19) RFE relevance masks
    spring_masks: jnp.ndarray  # (F, 19) part bindings
    methods: dict  # name -> MethodMaps
    feature_mean: jnp.ndarray  # (19,) of the raw features
    feature_std: jnp.ndarray  # (19,)
    train_measurements: jnp.ndarray  # (N_train, 19) mm, kg
    test_measurements: jnp.ndarray  # (N_test, 19)
    residual_modes: jnp.ndarray  # (K, V, 3) metres: the population beyond the features (jaxbody.residual)
    arm_shares: jnp.ndarray  # (2, V) each vertex's share of the left and right arm (jaxbody.articulation)
    shoulder_rings: jnp.ndarray  # (2, V) weights whose product with the vertices is each shoulder's centre
    imputer: Imputer  # fitted on train_measurements (derived, not stored in the file)
    test_ids: tuple = eqx.field(static=True)
    definition: MeasurementDefinition
    sex: str = eqx.field(static=True)
    config_json: str = eqx.field(static=True)  # the training config, as JSON (hashable)
    dataset_hash: str = eqx.field(static=True)

    @property
    def n_vertices(self) -> int:
        return self.template.shape[0]

    @property
    def config(self) -> dict:
        return json.loads(self.config_json)

    def reshape(self, measurements: dict, method: str = "rfe", *, impute: bool = True, solver: str = "collapsed"):
        """A body from measurements (mm, kg); see :func:`jaxbody.reshape.reshape`."""
        from jaxbody.reshape import reshape

        return reshape(self, measurements, method, impute=impute, solver=solver)


def collapse(solver, w, q0, *, tol: float = 1e-9):
    """The (V, 3, D + 1) vertex basis of an affine deformation model.

    Column j < D is the displacement caused by feature j (deformation W_j,
    linear part); column D the displacement of the constant part Q0 - I.
    One CG solve in float64 over all 3 (D + 1) right-hand sides.
    """
    f, d, _ = w.shape
    q = np.concatenate([np.transpose(w, (1, 0, 2)), (q0 - np.eye(3).reshape(1, 9))[None]], axis=0)
    rhs = right_hand_side(solver, jnp.asarray(q.reshape(d + 1, f, 3, 3), jnp.float32))
    disp, res = solve_displacements(solver, rhs, tol=tol, float64=True)
    if res > 1e-6:
        raise RuntimeError(f"the collapse solve did not converge (relative residual {res:.2e})")
    return np.asarray(disp).reshape(-1, d + 1, 3).transpose(0, 2, 1).astype(np.float32)


def build_methods(template, faces, fits: dict[str, tuple[np.ndarray, np.ndarray]]) -> dict:
    solver = make_solver(template, faces)
    return {
        name: MethodMaps.of(w, q0, collapse(solver, w, q0), template)
        for name, (w, q0) in fits.items()
    }


# --- Storage ------------------------------------------------------------------------

def _digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k])
        h.update(k.encode() + str(a.dtype).encode() + str(a.shape).encode() + a.tobytes())
    return h.hexdigest()


def save_model(model: BodyModel, path: str | Path) -> Path:
    """Write the model atomically as one .npz with a JSON header and a checksum."""
    path = Path(path)
    arrays: dict[str, np.ndarray] = dict(
        template=np.asarray(model.template), faces=np.asarray(model.faces), masks=np.asarray(model.masks),
        spring_masks=np.asarray(model.spring_masks), feature_mean=np.asarray(model.feature_mean),
        feature_std=np.asarray(model.feature_std), train_measurements=np.asarray(model.train_measurements),
        test_measurements=np.asarray(model.test_measurements), test_ids=np.asarray(model.test_ids, dtype=str),
        residual_modes=np.asarray(model.residual_modes), arm_shares=np.asarray(model.arm_shares),
        shoulder_rings=np.asarray(model.shoulder_rings),
    )
    for name, mm in model.methods.items():
        for field in ("w", "q0", "basis"):
            arrays[f"{name}.{field}"] = np.asarray(getattr(mm, field))
    for field in _DEF_FIELDS:
        arrays[f"definition.{field}"] = np.asarray(getattr(model.definition, field))
    header = dict(
        format="jaxbody.BodyModel", format_version=FORMAT_VERSION, sex=model.sex, methods=list(model.methods),
        config=json.loads(model.config_json), dataset_hash=model.dataset_hash,
        measurement_names=list(MEASUREMENT_NAMES),
        definition=dict(n_vertices=model.definition.n_vertices, kinds=list(model.definition.kinds),
                        density=model.definition.density, topology=model.definition.topology),
        sha256=_digest(arrays),
    )
    buf = io.BytesIO()
    np.savez(buf, header=np.array(json.dumps(header)), **arrays)
    atomic_write_bytes(path, buf.getvalue())
    return path


def read_model(path: str | Path) -> BodyModel:
    """Load a model file, checking its format version and checksum."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no model file at {path}: train one with `jaxbody train`")
    try:
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(str(z["header"]))
            arrays = {k: z[k] for k in z.files if k != "header"}
    except (zipfile.BadZipFile, EOFError, OSError, KeyError, ValueError) as e:
        raise ValueError(f"{path} is truncated or corrupt ({type(e).__name__}: {e}); train it again") from e
    if header.get("format") != "jaxbody.BodyModel":
        raise ValueError(f"{path} is not a jaxbody model file")
    if header.get("format_version") != FORMAT_VERSION:
        raise ValueError(
            f"{path} has model format version {header.get('format_version')}; this jaxbody reads version "
            f"{FORMAT_VERSION}: retrain it with `jaxbody train`"
        )
    if _digest(arrays) != header.get("sha256"):
        raise ValueError(f"{path} fails its checksum: the file is damaged or was modified; train it again")
    definition = _definition_from_arrays(
        header["definition"], {f: arrays[f"definition.{f}"] for f in _DEF_FIELDS}
    )
    methods = {m: MethodMaps.of(*(arrays[f"{m}.{f}"] for f in ("w", "q0", "basis")), arrays["template"])
               for m in header["methods"]}
    return BodyModel(
        template=jnp.asarray(arrays["template"]), faces=jnp.asarray(arrays["faces"]),
        masks=jnp.asarray(arrays["masks"]), spring_masks=jnp.asarray(arrays["spring_masks"]), methods=methods,
        feature_mean=jnp.asarray(arrays["feature_mean"]), feature_std=jnp.asarray(arrays["feature_std"]),
        train_measurements=jnp.asarray(arrays["train_measurements"]),
        imputer=Imputer.fit(arrays["train_measurements"]),
        test_measurements=jnp.asarray(arrays["test_measurements"]),
        residual_modes=jnp.asarray(arrays["residual_modes"]), arm_shares=jnp.asarray(arrays["arm_shares"]),
        shoulder_rings=jnp.asarray(arrays["shoulder_rings"]), test_ids=tuple(arrays["test_ids"].tolist()),
        definition=definition, sex=header["sex"], config_json=json.dumps(header["config"]),
        dataset_hash=header["dataset_hash"],
    )


def cache_dir() -> Path:
    return Path(os.environ.get("JAXBODY_CACHE", Path.home() / ".cache" / "jaxbody"))


def default_model_path(sex: str) -> Path:
    return cache_dir() / f"model-{sex}.npz"


def load_model(path: str | Path | None = None, sex: str | None = None) -> BodyModel:
    """Load a trained model; with no path, the default one in the cache directory.

    The cache is ``~/.cache/jaxbody`` (override with the JAXBODY_CACHE variable);
    `jaxbody train --config configs/default.toml` (or `jaxbody demo`) fills it.
    """
    if sex not in (None, "female", "male"):
        raise ValueError(f"sex must be 'female' or 'male', got {sex!r}")
    if path is None:
        sex = sex or "female"
        path = default_model_path(sex)
        if not path.exists():
            raise FileNotFoundError(
                f"no default {sex} model at {path}: run `jaxbody train --config configs/default.toml` first"
            )
    model = read_model(path)
    if sex is not None and model.sex != sex:
        raise ValueError(f"{path} is a {model.sex} model, not {sex}")
    return model


