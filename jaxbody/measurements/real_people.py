"""What real people measure: statistics of the SPRING release's CAESAR-derived tables, shipped.

The release of Zeng, Fu and Chao (MIT, (c) 2019 Yanhong Zeng) measures 1531
women and 1217 men (CAESAR scans registered to SPRING) with its control
points, which jaxbody's Anny definition carries over
(``tools/derive_anny_definition.py``). The raw tables are never shipped; what
is derived from them is (``tools/derive_real_people.py`` writes
``real_people.npz``): per sex the count, mean, std, correlation matrix and
per-measurement extremes of the 19 measurements (mm, kg), the Anny
parameters fitted to each person (:mod:`jaxbody.data.calibration`) and the
smooth correction that makes each fitted body measure its person
(:mod:`jaxbody.training.correction`).

The plausible range of a measurement is the real extremes widened by
MARGIN_STD real standard deviations on each side, its low end never below
MARGIN_FLOOR of the smallest real value: every person of the tables lies inside
it, and a value given in the wrong unit (a height of 170, in cm; a chest of
30, in cm) lies outside. MARGIN_STD is set on people the range was not built
from: on random half splits of each table the held-out half's values pass the
other half's extremes by up to about 6 std (the men's knee) and stay above
0.89 of its smallest value (docs/real_people.md, from
``benchmarks/real_people.py``), so a range built on all the people keeps room
for people not in the tables (a test checks a half-built range on the other
half).
"""

from __future__ import annotations

import functools
from importlib import resources
from pathlib import Path
from typing import NamedTuple

import numpy as np

from jaxbody.data.container import read_container

__all__ = ["RealStatistics", "real_statistics", "real_parameters", "real_corrections", "statistics_of",
           "shipped_path", "FORMAT", "FORMAT_VERSION", "MARGIN_STD", "MARGIN_FLOOR", "ATTRIBUTION"]

FORMAT = "jaxbody.RealPeople"
FORMAT_VERSION = 2  # 2: each body's correction (the amplitudes of jaxbody.training.correction)
MARGIN_STD = 8.0  # std beyond the real extremes (the half splits need up to about 6)
MARGIN_FLOOR = 0.5  # the low end at least this share of the smallest real value (the splits need down to 0.89)
ATTRIBUTION = ("derived from the CAESAR-based measurement tables of the SPRING release of Zeng, Fu and Chao, "
               "3D Human Body Reshaping with Anthropometric Modeling (ICIMCS 2017); MIT, (c) 2019 Yanhong Zeng")


class RealStatistics(NamedTuple):
    """The 19 measurements (mm, kg) of one sex's real people, summarized.

    Attributes:
        n: people in the table.
        mean, std: (19,) per measurement (population std, ddof 0).
        corr: (19, 19) correlation matrix.
        low, high: (19,) the plausible range (extremes widened by MARGIN_STD std, the low end at least
            MARGIN_FLOOR of the smallest value).
    """

    n: int
    mean: np.ndarray
    std: np.ndarray
    corr: np.ndarray
    low: np.ndarray
    high: np.ndarray


def statistics_of(table: np.ndarray) -> RealStatistics:
    """The statistics of an (n, 19) table of real people (mm, kg)."""
    t = np.asarray(table, np.float64)
    if t.ndim != 2 or t.shape[1] != 19 or len(t) < 21 or not np.isfinite(t).all():
        raise ValueError(f"expected a finite (n >= 21, 19) table, got shape {t.shape}")
    mean, std = t.mean(0), t.std(0)
    return RealStatistics(len(t), mean, std, np.corrcoef(t, rowvar=False),
                          np.maximum(t.min(0) - MARGIN_STD * std, MARGIN_FLOOR * t.min(0)), t.max(0) + MARGIN_STD * std)


def shipped_path() -> Path:
    return Path(str(resources.files("jaxbody.measurements") / "real_people.npz"))


@functools.lru_cache(maxsize=4)
def _read_cached(path: str):
    _, arrays = read_container(path, FORMAT, FORMAT_VERSION,
                               remedy="regenerate it with python tools/derive_real_people.py")
    for a in arrays.values():
        a.setflags(write=False)  # shared between callers
    return arrays


def _read(path=None):
    # Every reshape checks its input against these ranges: the file is read once per process.
    return None, _read_cached(str(Path(path or shipped_path()).resolve()))


def real_statistics(sex: str, path: str | Path | None = None) -> RealStatistics:
    """The shipped statistics of real people of one sex ("female" or "male")."""
    if sex not in ("female", "male"):
        raise ValueError(f"sex must be 'female' or 'male', got {sex!r}")
    _, a = _read(path)
    return RealStatistics(int(a[f"{sex}.n"]), *(a[f"{sex}.{k}"] for k in ("mean", "std", "corr", "low", "high")))


def real_parameters(sex: str, path: str | Path | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Anny bodies fitted to each real person of one sex.

    Returns ``(phenotype (n, 6), local changes (n, L), fitted measurements (n, 19))``:
    the parameters of :func:`jaxbody.data.synth.synthesize_parameters` and what
    the body measures, row i fitted to the table's row i.
    """
    if sex not in ("female", "male"):
        raise ValueError(f"sex must be 'female' or 'male', got {sex!r}")
    _, a = _read(path)
    return a[f"{sex}.phenotype"], a[f"{sex}.local"], a[f"{sex}.fitted"]


def real_corrections(sex: str, path: str | Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Each fitted body's correction toward its real person: ``(amplitudes (n, K), measured (n, 19))``.

    The amplitudes of :func:`jaxbody.training.correction.correction_fields` (in
    FIELD_UNITS, row i for the table's row i) and what the corrected body
    measures (its person's values within 1 mm and 0.1 kg, where the
    correction reached them).
    """
    if sex not in ("female", "male"):
        raise ValueError(f"sex must be 'female' or 'male', got {sex!r}")
    _, a = _read(path)
    return a[f"{sex}.correction"], a[f"{sex}.corrected"]
