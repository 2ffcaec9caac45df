"""The default population: adult bodies synthesized with the Anny body model.

Anny (NAVER, Apache-2.0, CC0 assets) is MakeHuman's parametric body: a few
phenotype sliders (gender, age, muscle, weight, height, proportions) blend a
set of shapes, and 256 "local changes" edit parts of the body. Six sliders
alone give a population far narrower than real people, so each body also gets
random local changes of the torso, hips, stomach, buttocks, arms, legs and the
``measure-*`` targets (no face details).

The sampling distribution (:class:`PopulationDistribution`) is documented
field by field and recorded in the dataset's provenance; sampling uses numpy's
``default_rng(seed)`` only, so a seed gives the same bodies on any machine.

Anny builds its model on first use (about 3 minutes on a 2-core machine) and
caches about 1 GB in ``~/.cache/anny``.
"""

from __future__ import annotations

import dataclasses
import functools
import sys
import time
from typing import Any

import numpy as np

from jaxbody.data.dataset import BodyDataset
from jaxbody.data.mesh_graph import place_on_floor

__all__ = ["PopulationDistribution", "sample_parameters", "synthesize", "synthesize_parameters", "PHENOTYPES",
           "anny_model", "anny_faces", "mean_body",
           "age_slider", "LOCAL_CHANGES", "MAX_BODIES", "WEIGHT_LIMIT"]

# Body (not face) local changes of Anny that vary between real adults. Pairs
# "l-..."/"r-..." are drawn as one shared value plus a small asymmetry.
LOCAL_CHANGES: tuple[str, ...] = (
    # torso
    "torso-scale-depth-incr", "torso-scale-horiz-incr", "torso-vshape-incr",
    "torso-muscle-dorsi-incr", "torso-muscle-pectoral-incr",
    "measure-bust-circ-incr", "measure-underbust-circ-incr", "measure-waist-circ-incr",
    "measure-frontchest-dist-incr", "measure-shoulder-dist-incr", "measure-napetowaist-dist-incr",
    "breast-dist-incr", "breast-point-incr", "breast-volume-vert-up", "breast-trans-up",
    # hips, stomach, buttocks
    "hip-scale-horiz-incr", "hip-scale-depth-incr", "hip-waist-up", "measure-hips-circ-incr",
    "measure-waisttohip-dist-incr", "stomach-pregnant-incr", "stomach-tone-incr", "buttocks-volume-incr",
    "pelvis-tone-incr",
    # neck
    "measure-neck-circ-incr", "measure-neck-height-incr", "neck-scale-depth-incr", "neck-scale-horiz-incr",
    # arms
    "measure-upperarm-length-incr", "measure-lowerarm-length-incr", "measure-upperarm-circ-incr",
    "measure-wrist-circ-incr", "l-upperarm-fat-incr", "r-upperarm-fat-incr", "l-upperarm-muscle-incr",
    "r-upperarm-muscle-incr", "l-lowerarm-fat-incr", "r-lowerarm-fat-incr",
    # legs
    "measure-upperleg-height-incr", "measure-lowerleg-height-incr", "measure-thigh-circ-incr",
    "measure-knee-circ-incr", "measure-calf-circ-incr", "measure-ankle-circ-incr",
    "l-upperleg-fat-incr", "r-upperleg-fat-incr", "l-upperleg-muscle-incr", "r-upperleg-muscle-incr",
    "l-lowerleg-fat-incr", "r-lowerleg-fat-incr", "l-lowerleg-muscle-incr", "r-lowerleg-muscle-incr",
)
# Local changes that grow with overall girth (see PopulationDistribution.girth_loading).
GIRTH_CHANGES: tuple[str, ...] = (
    "measure-waist-circ-incr", "measure-hips-circ-incr", "measure-bust-circ-incr",
    "measure-underbust-circ-incr", "stomach-pregnant-incr", "measure-upperarm-circ-incr",
    "measure-thigh-circ-incr", "measure-neck-circ-incr", "l-upperleg-fat-incr",
)
PHENOTYPES = ("gender", "age", "muscle", "weight", "height", "proportions")
# Anny's heaviest target is lighter than the heaviest real people (a 1.0 weight
# slider at average height is about 71 kg against real women up to 184 kg).
# Anny extrapolates its phenotype blend linearly beyond the targets; the
# calibration lets the weight slider go this far, as long as the body stays
# smooth (jaxbody.data.creases). The synthetic distribution stays in [0, 1].
WEIGHT_LIMIT = 3.0


@dataclasses.dataclass(frozen=True)
class PopulationDistribution:
    """How the phenotype and local changes of one body are drawn.

    Anny's sliders are in [0, 1] (0.5 is the average); local changes in [-1, 1].

    Attributes:
        age_years: morphological age, uniform on this range, mapped to Anny's
            age slider by Anny's own calibration anchors.
        height_mean, height_std: Anny's height slider ~ Normal, clipped to [0, 1].
        weight_mean, weight_std: weight slider ~ Normal, clipped to [0, 1].
        weight_skew: the weight slider's right tail: a body above the mean has
            its excess multiplied by this (real weight is right-skewed).
        muscle_mean, muscle_std: muscle slider ~ Normal, clipped.
        proportions_mean, proportions_std: proportions slider ~ Normal, clipped.
        local_std: std of each local change ~ Normal, clipped to [-1, 1].
        asymmetry_std: std of the extra left/right difference of paired changes.
        height_weight_corr: correlation between the height and weight sliders.
        girth_loading: real girths move together with weight (correlation about
            0.9), so one standard-normal "girth" factor drives the weight slider
            and, with this loading, each local change named in GIRTH_CHANGES.
        girth_shift: mean of the GIRTH_CHANGES (Anny's average adult is slimmer
            than the CAESAR average at the same weight slider).
        arm_length_shift: mean of the two arm-length local changes (Anny's arms
            are short next to CAESAR bodies of the same stature).
        local_stds: (local change, std) overrides of local_std, where one
            change alone spreads its measurement wider than real people's.
        local_means: further (local change, mean) shifts, each tuned so that
            the matching measurement's mean meets the CAESAR women's (see
            docs/realism.md); every other local change has mean 0.
    """

    age_years: tuple[float, float] = (18.0, 65.0)
    weight_skew: float = 1.5
    muscle_mean: float = 0.5
    muscle_std: float = 0.15
    proportions_mean: float = 0.5
    proportions_std: float = 0.2
    local_std: float = 0.3
    asymmetry_std: float = 0.05
    height_weight_corr: float = 0.2
    height_mean: float = 0.37
    height_std: float = 0.06
    weight_mean: float = 0.65
    weight_std: float = 0.2
    girth_loading: float = 0.4
    girth_shift: float = 0.5
    arm_length_shift: float = 0.62
    local_stds: tuple[tuple[str, float], ...] = (("measure-wrist-circ-incr", 0.12),)
    local_means: tuple[tuple[str, float], ...] = (
        ("measure-hips-circ-incr", -0.5),
        ("measure-shoulder-dist-incr", -0.6),
        ("measure-upperarm-circ-incr", 0.4),
        ("measure-wrist-circ-incr", 0.2),
        ("measure-knee-circ-incr", -0.5),
        ("measure-neck-circ-incr", 0.3),
    )

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["local_means"] = dict(self.local_means)
        d["local_stds"] = dict(self.local_stds)
        return d


# Anny's calibration maps morphological age (years) to its age slider.
_AGE_YEARS = np.array([0.0, 1.0, 4.0, 11.0, 16.0, 18.0, 64.0, 110.0])
_AGE_SLIDER = np.array([0.0, 0.05, 0.215, 0.415, 0.67, 0.77, 0.83, 1.0])
FEMALE, MALE = 1.0, 0.0  # Anny's gender slider: 1.0 is female, 0.0 male
MAX_BODIES = 50_000  # 8.2 GB of float32 vertices (165 kB a body): room to save them on a 24 GB machine


def age_slider(years):
    """Anny's age slider value of a morphological age in years (Anny's own calibration anchors)."""
    return np.interp(years, _AGE_YEARS, _AGE_SLIDER)


def sample_parameters(sex: str, n: int, seed: int, dist: PopulationDistribution | None = None):
    """Draw n bodies' parameters. Returns (phenotype (n, 6), local changes (n, L)), float64."""
    if sex not in ("female", "male"):
        raise ValueError(f"sex must be 'female' or 'male', got {sex!r}")
    if not isinstance(n, (int, np.integer)) or not 1 <= n <= MAX_BODIES:
        raise ValueError(f"n must be a whole number from 1 to {MAX_BODIES}, got {n!r}")
    dist = dist or PopulationDistribution()
    rng = np.random.default_rng(seed)
    years = rng.uniform(*dist.age_years, size=n)
    age = age_slider(years)
    z = rng.standard_normal((n, 2))
    c = dist.height_weight_corr
    zh, zw = z[:, 0], c * z[:, 0] + np.sqrt(1 - c**2) * z[:, 1]
    height = dist.height_mean + dist.height_std * zh
    w = dist.weight_std * zw
    weight = dist.weight_mean + np.where(w > 0, w * dist.weight_skew, w)
    muscle = dist.muscle_mean + dist.muscle_std * rng.standard_normal(n)
    proportions = dist.proportions_mean + dist.proportions_std * rng.standard_normal(n)
    gender = np.full(n, FEMALE if sex == "female" else MALE)
    pheno = np.stack([gender, age, muscle, weight, height, proportions], axis=1)
    pheno[:, 2:] = np.clip(pheno[:, 2:], 0.0, 1.0)

    stds = np.full(len(LOCAL_CHANGES), dist.local_std)
    for name, std in dist.local_stds:
        stds[LOCAL_CHANGES.index(name)] = std
    local = stds * rng.standard_normal((n, len(LOCAL_CHANGES)))
    for name in GIRTH_CHANGES:
        local[:, LOCAL_CHANGES.index(name)] += dist.girth_shift + dist.girth_loading * zw
    for name in ("measure-upperarm-length-incr", "measure-lowerarm-length-incr"):
        local[:, LOCAL_CHANGES.index(name)] += dist.arm_length_shift
    for name, mean in dist.local_means:
        local[:, LOCAL_CHANGES.index(name)] += mean
    # Paired left/right changes: the right one is the left one plus a small asymmetry.
    for j, name in enumerate(LOCAL_CHANGES):
        if name.startswith("r-"):
            left = LOCAL_CHANGES.index("l-" + name[2:])
            local[:, j] = local[:, left] + dist.asymmetry_std * rng.standard_normal(n)
    return pheno, np.clip(local, -1.0, 1.0)


def _quiet_warp() -> None:
    """Keep Warp (Anny's skinning) from printing its start-up banner and kernel loads to stdout, where a
    command's ``--json`` goes: only its warnings and errors are left (they go to stderr)."""
    try:
        import warp
    except ImportError:
        return
    warp.config.log_level = max(warp.config.log_level, warp.LOG_WARNING)


@functools.lru_cache(maxsize=1)
def anny_model():
    """The Anny model with the local changes jaxbody samples (built once, then cached)."""
    _quiet_warp()
    try:
        import anny
    except ImportError as e:
        raise ImportError(
            "synthesizing bodies needs the anny extra: pip install 'jaxbody[anny]' torch==2.13.0"
        ) from e
    import torch
    from anny.paths import get_anny_cache_path

    torch.set_grad_enabled(False)
    cache = get_anny_cache_path()
    first = not (cache.is_dir() and any(cache.iterdir()))
    if first:  # minutes with no word would look like a hang: say what it is (stderr, so --json stays clean)
        print(f"jaxbody: building Anny's body model once (about 1 to 3 minutes on 2 cores; cached in {cache}, "
              "about 1 GB)...", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    # Inside [0, 1] extrapolation changes nothing (the same blend weights); beyond, it
    # is what lets a weight slider above 1 (WEIGHT_LIMIT) make a heavier body.
    model = anny.Anny(local_changes=list(LOCAL_CHANGES), extrapolate_phenotypes=True)
    if first:
        print(f"jaxbody: Anny's body model built in {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    return model


def _anny_rest_vertices(pheno: np.ndarray, local: np.ndarray) -> np.ndarray:
    import torch

    model = anny_model()
    with torch.no_grad():
        out = model(
            phenotype_kwargs={k: torch.as_tensor(pheno[:, i], dtype=model.dtype) for i, k in enumerate(PHENOTYPES)},
            local_changes_kwargs={
                k: torch.as_tensor(local[:, i], dtype=model.dtype) for i, k in enumerate(LOCAL_CHANGES)
            },
        )
    return out["rest_vertices"].cpu().numpy()


def anny_faces() -> np.ndarray:
    return anny_model().get_triangular_faces().cpu().numpy().astype(np.int32)


def mean_body(sex: str, age_years: float = 40.0) -> np.ndarray:
    """(V, 3) the Anny adult of that sex and age, other sliders 0.5, no local change."""
    age = float(age_slider(age_years))
    pheno = np.array([[FEMALE if sex == "female" else MALE, age, 0.5, 0.5, 0.5, 0.5]])
    return place_on_floor(_anny_rest_vertices(pheno, np.zeros((1, len(LOCAL_CHANGES)))))[0]


def synthesize(
    sex: str,
    n: int,
    seed: int = 0,
    *,
    distribution: PopulationDistribution | None = None,
    batch_size: int = 100,
    progress: bool = True,
) -> BodyDataset:
    """Synthesize n adult bodies of one sex with Anny, in its rest A-pose.

    Deterministic per (sex, n, seed, distribution). Vertices are float32
    metres, Z up, feet at z = 0, centred in x and y.
    """
    dist = distribution or PopulationDistribution()
    pheno, local = sample_parameters(sex, n, seed, dist)
    return synthesize_parameters(sex, pheno, local, ids=[f"anny-{sex}-{seed}-{i:05d}" for i in range(n)],
                                 provenance=dict(seed=seed, distribution=dist.as_dict()), batch_size=batch_size,
                                 progress=progress)


def synthesize_parameters(sex: str, phenotype: np.ndarray, local: np.ndarray, *, ids=None, provenance=None,
                          batch_size: int = 100, progress: bool = True) -> BodyDataset:
    """The Anny bodies of given parameters: phenotype (n, 6) in PHENOTYPES order, local (n, L) in LOCAL_CHANGES order.

    Sliders must lie in [0, 1] (Anny's range; the weight slider in [0, WEIGHT_LIMIT])
    and local changes in [-1, 1].
    """
    from tqdm.auto import tqdm

    pheno, local = np.asarray(phenotype, np.float64), np.asarray(local, np.float64)
    n = len(pheno)
    if pheno.shape != (n, len(PHENOTYPES)) or local.shape != (n, len(LOCAL_CHANGES)) or not 1 <= n <= MAX_BODIES:
        raise ValueError(f"expected phenotype (n, {len(PHENOTYPES)}) and local changes (n, {len(LOCAL_CHANGES)}) "
                         f"for 1 <= n <= {MAX_BODIES}, got {pheno.shape} and {local.shape}")
    high = np.where(np.arange(len(PHENOTYPES)) == PHENOTYPES.index("weight"), WEIGHT_LIMIT, 1.0)
    if not (np.isfinite(pheno).all() and np.isfinite(local).all()) or pheno.min() < 0 or (pheno > high).any() \
            or np.abs(local).max() > 1:
        raise ValueError(f"phenotype sliders must lie in [0, 1] (the weight slider in [0, {WEIGHT_LIMIT}]) "
                         "and local changes in [-1, 1]")
    faces = anny_faces()
    verts = np.empty((n, anny_model().template_vertices.shape[0], 3), dtype=np.float32)
    with tqdm(total=n, desc=f"anny {sex}", unit="body", disable=not progress) as bar:
        for i in range(0, n, batch_size):
            chunk = slice(i, i + batch_size)
            verts[chunk] = place_on_floor(_anny_rest_vertices(pheno[chunk], local[chunk]))
            bar.update(min(batch_size, n - i))
    import anny

    return BodyDataset(
        vertices=verts,
        faces=faces,
        sex=np.full(n, sex),
        ids=np.array(ids if ids is not None else [f"anny-{sex}-{i:05d}" for i in range(n)]),
        provenance=dict(source="anny", anny_version=anny.__version__, sex=sex, n=n, **(provenance or {}),
                        parameter_names=list(PHENOTYPES) + list(LOCAL_CHANGES)),
        parameters=np.concatenate([pheno, local], axis=1),
    )
