"""The offline stage end to end: from a body population to trained model files.

measure -> deformations -> Selector (RFE masks) -> per-facet maps (RFE-local,
SPRING) and the global PCA map -> collapsed vertex bases -> residual modes ->
model file. A config (TOML: ``[data]`` where the bodies come from, ``[train]``
the settings) names the run; the shipped ones are package data
(``jaxbody.configs``: ``default``, ``quick``, ``spring``).
"""

from __future__ import annotations

import functools
import json
import time
import tomllib
from importlib import resources
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from jaxbody.data.dataset import BodyDataset
from jaxbody.data.mesh_graph import smooth_basis
from jaxbody.deformation.articulation import arm_weights, check_limbs, leg_weights
from jaxbody.deformation.gradients import deformation_gradients_batch
from jaxbody.measurements.definition import MeasurementDefinition
from jaxbody.measurements.features import standardize, transform
from jaxbody.measurements.loading import load_definition
from jaxbody.measurements.measure import measure_batch
from jaxbody.measurements.real_people import MARGIN_FLOOR, MARGIN_STD, real_statistics
from jaxbody.model.body_model import PLAUSIBLE_STD, BodyModel, assemble
from jaxbody.model.file import default_model_path, save_model
from jaxbody.model.imputer import Imputer
from jaxbody.model.measure_basis import build_measure_basis
from jaxbody.training.body_parts import anny_vertex_parts, facet_parts, spring_vertex_parts, union_masks
from jaxbody.training.collapse import build_methods
from jaxbody.training.facet_maps import fit_facet_maps
from jaxbody.training.global_map import fit_global_pair
from jaxbody.training.local_fields import local_fields
from jaxbody.training.residual import residual_modes
from jaxbody.training.selector import rfe_masks

__all__ = ["train", "train_from_config", "split", "load_config", "config_path", "imputer_for", "SHIPPED_CONFIGS",
           "SMOOTH_MODES", "store_default_lift"]

SHIPPED_CONFIGS = ("default", "quick", "spring")

SMOOTH_MODES = 24  # the mesh's smooth modes a model keeps for refinement (jaxbody.online.refine)
DEFAULTS = dict(test_fraction=0.1, split_seed=0, k=9, ridge=0.0, pca_components=10, residual_modes=64)


def split(n: int, test_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Seeded (train, test) index split."""
    if not 0 <= test_fraction < 1:
        raise ValueError(f"test_fraction must be in [0, 1), got {test_fraction}")
    perm = np.random.default_rng(seed).permutation(n)
    n_test = int(round(test_fraction * n))
    return np.sort(perm[n_test:]), np.sort(perm[:n_test])


def imputer_for(train_config: dict, sex: str, train_measurements) -> tuple[Imputer, np.ndarray, np.ndarray, str]:
    """The model's Imputer and plausible range ``(imputer, low (19,), high (19,), what the range is)``.

    From the shipped real people's statistics when the [train] config says
    ``imputer = "real"`` (their extremes widened by MARGIN_STD std), else fitted on
    the training bodies' measurements (their mean +- PLAUSIBLE_STD std). The
    model file keeps them, so a model answers as it was trained, whatever ships later.
    """
    source = train_config.get("imputer", "population")
    if source == "real":
        st = real_statistics(sex)
        return (Imputer.from_statistics(st.mean, st.std, st.corr, st.n), np.asarray(st.low), np.asarray(st.high),
                f"real people's extremes +- {MARGIN_STD:g} std, at least {MARGIN_FLOOR:g} x the smallest")
    if source != "population":
        raise ValueError(f"[train] imputer must be 'real' or 'population', got {source!r}")
    imputer = Imputer.fit(np.asarray(train_measurements))
    mean, std = np.asarray(imputer.mean), np.asarray(imputer.std)
    return (imputer, mean - PLAUSIBLE_STD * std, mean + PLAUSIBLE_STD * std,
            f"training mean +- {PLAUSIBLE_STD:g} std")


def train(
    dataset: BodyDataset,
    definition: MeasurementDefinition,
    vertex_parts: np.ndarray,
    *,
    config: dict | None = None,
    log=print,
) -> BodyModel:
    """Train every method on a one-sex dataset.

    Args:
        dataset: the bodies (one sex, one topology).
        definition: the measurement definition of the topology.
        vertex_parts: (V,) the SPRING part (0..15) of every vertex (:mod:`jaxbody.training.body_parts`).
        config: the [train] settings (DEFAULTS for what is missing).
    """
    cfg = {**DEFAULTS, **(config or {})}
    sexes = set(dataset.sex)
    if len(sexes) != 1:
        raise ValueError(f"train one sex at a time; the dataset has {sorted(sexes)}")
    sex = str(sexes.pop())  # a numpy scalar would be a static array leaf of the model
    t0 = time.perf_counter()
    measurements = measure_batch(definition, dataset.vertices)
    tr, te = split(len(dataset), cfg["test_fraction"], cfg["split_seed"])
    if len(tr) < 25:
        raise ValueError(f"{len(tr)} training bodies are too few to fit 19 measurements: use at least 25")
    log(f"[{sex}] measured {len(dataset)} bodies ({time.perf_counter() - t0:.1f}s)")
    verts = dataset.vertices[tr]
    template = verts.mean(axis=0, dtype=np.float64).astype(np.float32)
    q, det = deformation_gradients_batch(verts, template, dataset.faces, with_determinants=True)
    log(f"[{sex}] deformations {q.shape} ({time.perf_counter() - t0:.1f}s)")

    raw = np.asarray(transform(measurements[tr]), np.float64)
    mean, std = raw.mean(0), raw.std(0)
    x = np.asarray(standardize(raw, mean, std), np.float64)
    masks = rfe_masks(x, det, k=int(cfg["k"]))
    log(f"[{sex}] RFE masks ({time.perf_counter() - t0:.1f}s)")
    vertex_parts = np.asarray(vertex_parts)
    if vertex_parts.shape != (dataset.n_vertices,):
        raise ValueError(f"vertex_parts must have one part per vertex ({dataset.n_vertices}), got {vertex_parts.shape}")
    spring = union_masks(vertex_parts, dataset.faces)  # the release's rule: the union of the corners' bindings
    fits = {
        "local_all": fit_facet_maps(x, q, np.ones_like(masks), ridge=float(cfg["ridge"])),  # no selection (ours)
        "rfe": fit_facet_maps(x, q, masks, ridge=float(cfg["ridge"])),
        "spring": fit_facet_maps(x, q, spring, ridge=float(cfg["ridge"])),
    }
    log(f"[{sex}] per-facet maps ({time.perf_counter() - t0:.1f}s)")
    # The release's global map (entries standardized) and ours (raw), sharing one centring of the deformations.
    fits["global"], fits["global_raw"] = fit_global_pair(x, q, int(cfg["pca_components"]))
    del q
    log(f"[{sex}] global maps ({time.perf_counter() - t0:.1f}s)")
    methods = build_methods(template, dataset.faces, fits)
    log(f"[{sex}] collapsed bases ({time.perf_counter() - t0:.1f}s)")
    rfe = methods["rfe"]
    modes = residual_modes(verts, x, np.asarray(rfe.linear), np.asarray(rfe.offset), int(cfg["residual_modes"]))
    log(f"[{sex}] {len(modes)} residual modes ({time.perf_counter() - t0:.1f}s)")
    parts = facet_parts(vertex_parts, dataset.faces)
    shares, rings = arm_weights(dataset.faces, parts, dataset.n_vertices)
    legs, hips = leg_weights(dataset.faces, parts, dataset.n_vertices)
    check_limbs(np.concatenate([shares, legs]))
    bases = {name: build_measure_basis(mm, definition) for name, mm in methods.items()}
    smooth = smooth_basis(np.asarray(dataset.faces), dataset.n_vertices, SMOOTH_MODES)
    fields = local_fields(template, np.asarray(dataset.faces), definition)
    imputer, low, high, what = imputer_for(cfg, sex, measurements[tr])
    log(f"[{sex}] measure bases, smooth modes, local fields ({time.perf_counter() - t0:.1f}s)")
    return assemble(
        template=jnp.asarray(template), faces=jnp.asarray(dataset.faces), masks=jnp.asarray(masks),
        spring_masks=jnp.asarray(spring), methods=methods, measure_bases=bases,
        feature_mean=jnp.asarray(mean, jnp.float32), feature_std=jnp.asarray(std, jnp.float32),
        train_measurements=jnp.asarray(measurements[tr]), imputer=imputer, plausible_low=low, plausible_high=high,
        plausible_source=what, test_measurements=jnp.asarray(measurements[te]), residual_modes=jnp.asarray(modes),
        smooth_modes=jnp.asarray(smooth), local_fields=jnp.asarray(fields), arm_shares=jnp.asarray(shares),
        shoulder_rings=jnp.asarray(rings), leg_shares=jnp.asarray(legs), hip_rings=jnp.asarray(hips),
        test_ids=tuple(dataset.ids[te].tolist()), definition=definition, sex=sex, config_json=json.dumps(cfg),
        dataset_hash=dataset.content_hash,
    )


def config_path(name_or_path: str | Path) -> Path:
    """The file of a config: a shipped one by name (``default``, ``quick``, ``spring``) or a path."""
    if str(name_or_path) in SHIPPED_CONFIGS:
        return Path(str(resources.files("jaxbody.configs") / f"{name_or_path}.toml"))
    return Path(name_or_path)


def load_config(name_or_path: str | Path) -> dict:
    """Read and check a training config (a shipped name or a TOML path)."""
    path = config_path(name_or_path)
    if not path.exists():
        raise FileNotFoundError(f"no config at {path}: name a TOML file or one of {', '.join(SHIPPED_CONFIGS)}")
    if path.is_dir():
        raise ValueError(f"{path} is a folder: name a TOML config file")
    try:
        with open(path, "rb") as fh:
            cfg = tomllib.load(fh)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path} is not a valid TOML config ({e})") from e
    if "data" not in cfg or "source" not in cfg["data"]:
        raise ValueError(f"{path}: needs a [data] table with a 'source' ('anny_real', 'anny' or 'spring_folder')")
    if cfg["data"]["source"] not in ("anny", "anny_real", "spring_folder"):
        raise ValueError(f"{path}: unknown data source {cfg['data']['source']!r}; use 'anny_real', 'anny' or "
                         "'spring_folder'")
    return cfg


def _resolve(cfg, key):
    """A path of the config's [data] table; a relative one is relative to the working folder."""
    if key not in cfg["data"]:
        raise ValueError(f"the config's [data] table needs {key!r} for source {cfg['data']['source']!r}")
    return Path(cfg["data"][key]).expanduser()


@functools.lru_cache(maxsize=2)
def anny_correction_fields(sex: str) -> np.ndarray:
    """The correction fields of the shipped Anny definition for one sex (read-only; built once a process: a
    benchmark that rebuilds the population per split would otherwise rebuild them every time)."""
    from jaxbody.training.correction import correction_fields

    fields = correction_fields(sex, load_definition("anny", sex=sex))
    fields.setflags(write=False)
    return fields


def real_population(sex: str, n: int | None = None, seed: int = 0, *, rows=None, progress: bool = True,
                    corrected: bool = True):
    """The calibrated population: Anny's closest body to each real person (:mod:`jaxbody.data.calibration`),
    each moved by its smooth correction until it measures its person (:mod:`jaxbody.training.correction`;
    ``corrected=False``: Anny's closest bodies as they are).

    All the shipped people of that sex, or ``rows`` of them, or a seeded
    random n of them.
    """
    import dataclasses

    from jaxbody.data.synth import synthesize_parameters
    from jaxbody.measurements.real_people import real_corrections, real_parameters
    from jaxbody.training.correction import apply_corrections

    pheno, local, _ = real_parameters(sex)
    if rows is None:
        rows = np.arange(len(pheno))
        if n is not None and int(n) < len(rows):
            rows = np.sort(np.random.default_rng(seed).choice(len(rows), int(n), replace=False))
    rows = np.asarray(rows)
    ds = synthesize_parameters(sex, pheno[rows], local[rows], ids=[f"real-{sex}-{i:05d}" for i in rows],
                               provenance=dict(calibrated_to="real people (jaxbody.measurements.real_people)",
                                               rows=rows.tolist(), corrected=bool(corrected)), progress=progress)
    if not corrected:
        return ds
    fields = anny_correction_fields(sex)
    return dataclasses.replace(ds, vertices=apply_corrections(ds.vertices, fields, real_corrections(sex)[0][rows]))


def config_dataset(cfg: dict, sex: str, *, n_override: int | None = None, progress: bool = True):
    """The bodies of one sex a loaded config trains on: ``(dataset, definition, vertex_parts)``."""
    if cfg["data"]["source"] in ("anny", "anny_real"):
        from jaxbody.data.synth import anny_model, synthesize

        if cfg["data"]["source"] == "anny":
            n = n_override or int(cfg["data"].get("n", 1500))
            ds = synthesize(sex, n, int(cfg["data"].get(f"seed_{sex}", 0)), progress=progress)
        else:
            ds = real_population(sex, n_override or cfg["data"].get("n"), int(cfg["data"].get(f"seed_{sex}", 0)),
                                 progress=progress)
        definition = load_definition("anny", sex=sex)
        model = anny_model()
        parts = anny_vertex_parts(list(model.bone_labels), model.vertex_bone_indices.numpy(),
                                  model.vertex_bone_weights.numpy())
    else:
        from jaxbody.data.spring import load_spring_folder
        from jaxbody.measurements.control_points import read_control_points

        ds = load_spring_folder(_resolve(cfg, "folder"), sex=sex, limit=n_override)
        definition = read_control_points(_resolve(cfg, "control_points"), ds.faces, ds.mean_vertices())
        parts = spring_vertex_parts(_resolve(cfg, "body_parts"))
    return ds, definition, parts


def train_from_config(config: str | Path = "default", out_dir: str | Path | None = None, *, progress=True,
                      n_override: int | None = None, log=print) -> list[Path]:
    """Synthesize or load the data of a config (a shipped name or a path), train each sex, write the model files.

    The files go to out_dir, or to the cache (:func:`jaxbody.model.default_model_path`). Returns their paths.
    A default model (written to the cache) also stores its default method's exact-mode lift there
    (:func:`jaxbody.model.space_measure.kept_lift`: the model read back and its lift built, a few seconds a
    sex), so the machine's first large exact batch reads it instead of building it.
    """
    cfg = load_config(config)
    tcfg = {**DEFAULTS, **cfg.get("train", {})}
    paths = []
    for sex in tcfg.get("sexes", ["female", "male"]):
        ds, definition, parts = config_dataset(cfg, sex, n_override=n_override, progress=progress)
        model = train(ds, definition, parts, config={k: v for k, v in tcfg.items() if k != "sexes"}, log=log)
        path = Path(out_dir) / f"model-{sex}.npz" if out_dir else default_model_path(sex)
        save_model(model, path)
        log(f"[{sex}] wrote {path}")
        if not out_dir:
            try:  # a cache's convenience: a lift that cannot be built or stored costs the first batch, not training
                store_default_lift(path)
            except (ValueError, OSError) as e:
                log(f"[{sex}] exact mode's lift not stored ({e}): the first large exact batch builds it")
        paths.append(path)
    return paths


def store_default_lift(path: str | Path) -> Path | None:
    """Build and store the exact-mode lift of the default method of the model file at ``path``; its stored path.

    Read back from the file, as every later call assembles the model (the lift is keyed by the space's
    content), so the stored lift is the one those calls read. None where the model has no default method or the
    cache cannot hold the lift.
    """
    from jaxbody.model.file import load_model
    from jaxbody.model.maps import DEFAULT_METHOD
    from jaxbody.model.space_measure import kept_lift, lift_path

    model = load_model(path)
    if DEFAULT_METHOD not in model.exact_spaces:
        return None
    space = model.exact_spaces[DEFAULT_METHOD]
    kept_lift(space)
    stored = lift_path(space)
    return stored if stored is not None and stored.exists() else None
