"""Is a request a human body? The whole request judged at once, beside the per-measurement ranges.

Each value alone may be plausible while the combination is not (a 165 cm
woman of 27 kg; a 30 cm chest on an average height). A request's given values
are judged jointly under the Imputer's model of the population (a Gaussian
with its mean and correlation; the default models' is real people's): the
squared Mahalanobis distance of k given values would follow a chi-square
with k degrees of freedom if people were Gaussian, so its tail probability
says how rare the combination is. Real people are not Gaussian in the tails:
among the release's 2748 people the farthest lies 20.8 std out (a woman, all
19 given; chi-square would call that a share of 1e-80), so the refusal is a
distance well beyond every real person, not a tail probability. The body mass
index is bounded too, as a direct physical check. REFUSE_DISTANCE is read
from ``refuse_distance.json`` beside this module, which
``tools/derive_refuse_distance.py`` writes: it is chosen on one half of each
table (the farthest person that an Imputer of a quarter of the table never saw
lies out) and checked on the other half (``docs/refuse_distance.md``). Two
thresholds:

- warn (tail share below WARN_SHARE): the answer carries a warning (the CLI
  prints it to stderr, the app shows it);
- refuse (distance above REFUSE_DISTANCE, or a BMI outside BMI_LIMITS): a
  ValueError naming the given value furthest from what the others make
  typical, and that typical value.

Before either, every given value must be a positive finite number, and height
and weight within HUMAN_LIMITS: the extremes ever recorded for adults (Guinness
World Records: shortest Chandra Bahadur Dangi, 54.6 cm, 2012; tallest Robert
Wadlow, 272 cm, 1940; lightest Lucia Zarate, 2.1 kg at 17, 1881; heaviest
Jon Brower Minnoch, an estimated 635 kg, 1978).

BMI_LIMITS are wider than any adult in the release's tables (CAESAR: 15 to
58 kg/m^2): below 10 or above 100 kg/m^2 no living adult has been recorded
(the WHO's severe thinness starts below 16; the heaviest documented people
are near 100+).
"""

from __future__ import annotations

import functools
import json
import math
from importlib import resources
from pathlib import Path

import numpy as np

from jaxbody.measurements.names import MEASUREMENT_NAMES, N_MEASUREMENTS, unit_of

__all__ = ["check_request", "check_values", "check_imputed", "check_geometry", "distance", "WARN_SHARE",
           "REFUSE_FILE", "read_refuse_distance", "BMI_LIMITS", "HUMAN_LIMITS", "BELOW", "chi_square_tail",
           "REFUSE_DISTANCE"]  # noqa: F822 (module __getattr__)

WARN_SHARE = 1e-3  # a combination rarer than this among the population is answered with a warning
REFUSE_FILE = Path(str(resources.files("jaxbody.measurements") / "refuse_distance.json"))
_REMEDY = ("restore it (reinstall jaxbody, or in a checkout git checkout jaxbody/measurements/refuse_distance.json), "
           "or derive it again: python benchmarks/regenerate.py --only refuse_distance")
BMI_LIMITS = (10.0, 100.0)  # kg/m^2, refused outside
HUMAN_LIMITS = {"height": (546.0, 2720.0), "weight": (2.1, 635.0)}  # mm, kg: adult records (module docstring)
_W, _H = MEASUREMENT_NAMES.index("weight"), MEASUREMENT_NAMES.index("height")
#: Pairs (a, b, why) where a body's a is less than its b by its geometry, not by statistics: no body has them the
#: other way (on the release's 2748 real people the largest a / b is 0.88, 0.81, 0.63 and 0.87 in turn).
BELOW = (("crotch_knee_floor", "outer_natural_waist_to_floor", "the crotch lies below the waist"),
         ("outer_natural_waist_to_floor", "height", "the waist lies below the crown"),
         ("neck_to_gluteal_hip", "height", "the back from neck to seat is part of the height"),
         ("maximum_thigh", "maximum_hip", "the hip girth goes round both thighs"))


def read_refuse_distance(path: str | Path | None = None) -> float:
    """REFUSE_DISTANCE (std, positive) from a file written by tools/derive_refuse_distance.py (default
    REFUSE_FILE, read when called).

    Raises:
        ValueError: the file is missing or unreadable, not JSON, or lacks a positive finite refuse_distance.
    """
    path = REFUSE_FILE if path is None else path
    try:
        value = json.loads(Path(path).read_text())["refuse_distance"]
        if isinstance(value, bool):
            raise TypeError("true or false is not a distance")
        value = float(value)
    except FileNotFoundError:
        raise ValueError(f"the refusal distance file {path} is missing: {_REMEDY}") from None
    except OSError as e:
        raise ValueError(f"the refusal distance file {path} could not be read ({e}): {_REMEDY}") from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise ValueError(f"the refusal distance file {path} is not what tools/derive_refuse_distance.py writes (a "
                         f"JSON object with refuse_distance; {type(e).__name__}: {e}): {_REMEDY}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"the refusal distance file {path} holds {value!r}, not a positive distance: {_REMEDY}")
    return value


@functools.lru_cache(maxsize=1)
def _refuse_distance() -> float:
    return read_refuse_distance()


def __getattr__(name: str) -> float:
    # Read on first use, not on import: the tool that writes the file imports this module, and must run without it.
    if name == "REFUSE_DISTANCE":
        return _refuse_distance()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _unit(i: int) -> str:
    return unit_of(MEASUREMENT_NAMES[i])


def check_request(imputer, rows: np.ndarray) -> list[str]:
    """Judge each (19,) request of ``rows`` ((n, 19) mm and kg, NaN where not given). Returns the warnings.

    Every far-fetched request of a batch gets its own warning, naming its
    index ("request 3: ...") when there is more than one request.

    Raises:
        ValueError: a request no person could have (see the module docstring),
            with the value furthest off and what the others make typical.
    """
    rows = np.atleast_2d(np.asarray(rows, np.float64))
    _check_physical(rows)
    check_geometry(rows)
    bmi = rows[:, _W] / (rows[:, _H] / 1000.0) ** 2
    bad = ~np.isnan(bmi) & ((bmi < BMI_LIMITS[0]) | (bmi > BMI_LIMITS[1]))
    if bad.any():
        r = int(np.argmax(bad))
        raise ValueError(f"{_which(r, rows)}weight {rows[r, _W]:g} kg at height {rows[r, _H]:g} mm is a body mass "
                         f"index of {bmi[r]:.1f} kg/m^2, outside what any adult has ({BMI_LIMITS[0]:g} to "
                         f"{BMI_LIMITS[1]:g}): check the two values and their units")
    mean, std = np.asarray(imputer.mean, np.float64), np.asarray(imputer.std, np.float64)
    corr = np.asarray(imputer.gram, np.float64)[:19, :19] / imputer.n
    z = (rows - mean) / std
    known = ~np.isnan(rows)
    found: dict[int, str] = {}
    for pattern in (known[:1] if len(known) == 1 else np.unique(known, axis=0)):
        k = int(pattern.sum())
        if k == 0:
            continue
        sel = np.nonzero((known == pattern).all(1))[0]
        idx = np.nonzero(pattern)[0]
        inv = np.linalg.inv(corr[np.ix_(idx, idx)])
        zk = z[np.ix_(sel, idx)]
        d2 = np.einsum("ni,ij,nj->n", zk, inv, zk)
        share = chi_square_tail(d2, k)
        far = np.nonzero(share < WARN_SHARE)[0]
        if not len(far):
            continue
        # Each given value against what the other given ones make typical (its conditional mean): the
        # leave-one-out residual of a Gaussian is (inv @ z) / diag(inv) in std, its conditional spread
        # 1 / sqrt(diag(inv)); the value furthest off is the one with the largest residual in those spreads.
        pz = zk[far] @ inv  # inv is symmetric
        resid = pz / np.diag(inv)
        js = np.argmax(np.abs(pz) / np.sqrt(np.diag(inv)), axis=1) if k > 1 else np.zeros(len(far), int)
        for q, (f, j) in enumerate(zip(far, js)):
            r, m = int(sel[f]), int(idx[j])
            typical = rows[r, m] - resid[q, j] * std[m] if k > 1 else mean[m]
            what = (f"{MEASUREMENT_NAMES[m]} = {rows[r, m]:g} {unit_of(MEASUREMENT_NAMES[m])} is furthest off; the "
                    f"other given values make about {typical:.0f} {unit_of(MEASUREMENT_NAMES[m])} typical" if k > 1
                    else f"{MEASUREMENT_NAMES[m]} = {rows[r, m]:g} {unit_of(MEASUREMENT_NAMES[m])} against a "
                         f"population mean of {typical:.0f} {unit_of(MEASUREMENT_NAMES[m])}")
            text = (f"the given values lie {np.sqrt(d2[f]):.1f} std from the population (Mahalanobis distance; a "
                    f"Gaussian population would have a share of {share[f]:.0e} as far out): {what}")
            if np.sqrt(d2[f]) > _refuse_distance():
                raise ValueError(f"{_which(r, rows)}no person has this combination: {text}. Check the values and "
                                 "their units")
            found[r] = _which(r, rows) + f"far outside the population: {text}"
    return [found[r] for r in sorted(found)]


def _which(r: int, rows: np.ndarray) -> str:
    """How a message names request r: by its index when there are several."""
    return f"request {r}: " if len(rows) > 1 else ""


def check_geometry(rows: np.ndarray) -> None:
    """Refuse a request whose given values contradict a body's geometry (BELOW), naming the two values.

    Raises:
        ValueError: the first request and pair that conflict.
    """
    rows = np.atleast_2d(np.asarray(rows, np.float64))
    for a, b, why in BELOW:
        i, j = MEASUREMENT_NAMES.index(a), MEASUREMENT_NAMES.index(b)
        with np.errstate(invalid="ignore"):
            bad = rows[:, i] >= rows[:, j]  # NaN (not given) compares False
        if bad.any():
            r = int(np.argmax(bad))
            raise ValueError(f"{_which(r, rows)}{a} = {rows[r, i]:g} mm is not less than {b} = {rows[r, j]:g} mm, "
                             f"which no body has ({why}): check the two values")


def _check_physical(rows: np.ndarray) -> None:
    """Positive finite values, height and weight within the adult records."""
    bad = np.isinf(rows) | (rows <= 0)
    if bad.any():
        r, i = (int(a[0]) for a in np.nonzero(bad))
        raise ValueError(f"{MEASUREMENT_NAMES[i]} = {rows[r, i]:g} {_unit(i)}: a body's measurements are positive "
                         "finite numbers (NaN marks one not given)")
    for name, (low, high) in HUMAN_LIMITS.items():
        i = MEASUREMENT_NAMES.index(name)
        v = rows[:, i]
        out = ~np.isnan(v) & ((v < low) | (v > high))
        if out.any():
            r = int(np.argmax(out))
            raise ValueError(f"{_which(r, rows)}{name} = {float(v[r]):g} {_unit(i)} is beyond any adult ever "
                             f"recorded ({low:g} to {high:g} {_unit(i)}): check the value and its unit ({_unit(i)})")


def check_imputed(rows: np.ndarray, given: np.ndarray) -> None:
    """Refuse imputed values (``~given``) that are not positive finite numbers: the request is too far out."""
    bad = ~given & ~(np.isfinite(rows) & (rows > 0))
    if bad.any():
        r, i = (int(a[0]) for a in np.nonzero(bad))
        raise ValueError(f"the given values make {MEASUREMENT_NAMES[i]} {rows[r, i]:.4g} {_unit(i)} (imputed), "
                         "which no body measures: check the given values and their units")


def check_values(imputer, values: dict) -> list[str]:
    """:func:`check_request` of one person's ``{name: value}`` (mm, kg)."""
    return check_request(imputer, np.array([float(values.get(k, np.nan)) for k in MEASUREMENT_NAMES]))


def chi_square_tail(x, k: int) -> np.ndarray:
    """P(X >= x) for X chi-square with k (a positive integer) degrees of freedom; ``x`` an array, >= 0.

    The closed form of the regularized upper gamma function at k / 2 (a finite
    series, with erfc for odd k), in log space so that no term overflows: the
    same values as ``scipy.stats.chi2.sf`` (tested), without scipy's import
    (0.2 s of every command's start).
    """
    if int(k) != k or k < 1:
        raise ValueError(f"the degrees of freedom must be a positive integer, got {k!r}")
    h = np.maximum(np.asarray(x, np.float64), 0.0) / 2.0
    log_h = np.log(np.where(h > 0, h, 1.0))
    # Even k: e^-h sum_{i < k/2} h^i / i!. Odd k: erfc(sqrt h) + e^-h sum_{i=1}^{(k-1)/2} h^(i-1/2) / Gamma(i+1/2).
    powers = np.arange(k // 2) if k % 2 == 0 else np.arange(1, (k - 1) // 2 + 1) - 0.5
    terms = np.exp(powers * log_h[..., None] - h[..., None] - np.array([math.lgamma(p + 1.0) for p in powers]))
    terms = np.where((h[..., None] == 0) & (powers > 0), 0.0, terms)  # 0^p = 0 for p > 0 (and 0^0 = 1)
    total = terms.sum(-1)
    if k % 2:
        total = total + np.vectorize(math.erfc, otypes=[np.float64])(np.sqrt(h))
    return np.minimum(total, 1.0)


def distance(imputer, values) -> tuple[float, int]:
        """How far a person's known values lie from the table: (Mahalanobis distance, how many were known).

        ``values``: (19,) mm and kg, NaN where unknown. The distance is in std
        under the Imputer's Gaussian (mean, correlation); its square follows a
        chi-square with as many degrees of freedom as values were known, so
        ``scipy.stats.chi2.sf(d ** 2, k)`` is the share of the table at least
        as far out.
        """
        v = np.asarray(values, np.float64).reshape(-1)
        if v.shape != (N_MEASUREMENTS,):
            raise ValueError(f"values must have shape (19,) with NaN for unknowns, got {np.shape(values)}")
        known = ~np.isnan(v)
        if not known.any():
            return 0.0, 0
        z = ((v - np.asarray(imputer.mean)) / np.asarray(imputer.std))[known]
        corr = (np.asarray(imputer.gram, np.float64)[:19, :19] / imputer.n)[np.ix_(known, known)]
        return float(np.sqrt(max(z @ np.linalg.solve(corr, z), 0.0))), int(known.sum())
