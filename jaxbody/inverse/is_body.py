"""Was it a body? The fit's verdict on a scan that it could fit only as something no person is.

The fit finds the model's closest body to any point set, so an ellipsoid or a
box gets a body too (a 2 m, 128 kg one for an icosphere scaled to 0.4 x 0.3 x
1.7 m). Two tests refuse such a scan, each with its reason:

- gaps: a body has gaps a scan of it never fills (between the legs, between
  the arms and the trunk, around the neck), which an ellipsoid, a box or a
  cylinder fitted as a body fills: the share of scan points inside the fitted
  body's convex hull yet more than GAP_DISTANCE from its surface is refused
  above MAX_GAP_SHARE. A partial scan has no points there either; loose
  clothing (a skirt) does, and is refused too, since the fit could not measure
  the body under it.
- the body itself: the values it is built from, or the ones it measures,
  lie more than REFUSE_DISTANCE std from real people (the refusal distance of
  requests, :mod:`jaxbody.measurements.plausibility`).

Before both, :func:`check_placed` refuses a scan that does not determine
where the body stands in it: the fit tries a few distinct placements (turned
by more than a quarter turn from each other) with shape and keeps the one that
fits best; when the next best fits nearly as well (its cost less than
MIN_PLACEMENT_MARGIN times the best's), the scan could be that body placed
either way, and a strip of one side, a featureless shape or too small a patch
reads so. After the full fit, :func:`check_spread` refuses a scan that
leaves the body's lengths nearly as uncertain as people vary
(:func:`jaxbody.inverse.uncertainty.spread_left` over MAX_SPREAD_LEFT): a strip
that placed a body the wrong way round fits its points worse and shows too
little to pin the lengths down, which one that placed it rightly does not (a
scan sparser than the fit's point budget is counted as if sampled to it: the
rule judges coverage and fit, not density).
These are reasons the fit measures, the same for every kind of scan; how much
of the surface it shows is not a rule (``seen_share`` is reported, and each
measurement's uncertainty follows what the scan shows).

MIN_PLACEMENT_MARGIN, MAX_SPREAD_LEFT and MAX_GAP_SHARE are read from
``scan_thresholds.json`` beside this module, which
``tools/derive_scan_thresholds.py`` writes: it chooses them on scans that no
report uses (fresh Anny bodies, posed ones, warps of the SPRING means;
ellipsoids, boxes, cylinders), the placement margin and the spread each so as
to refuse every wrongly placed body, the gap threshold on the scans those two
let through, and checks the choice on a second such split
(``docs/scan_thresholds.md``). ``fit_scan`` judges in that order: placement,
spread, then gaps and the distance from real people.
"""

from __future__ import annotations

import functools
import json
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.spatial import Delaunay, cKDTree

from jaxbody.data.mesh_graph import vertex_areas
from jaxbody.inverse.scan import ScanError
from jaxbody.measurements import plausibility
from jaxbody.measurements.plausibility import distance

__all__ = ["check_is_body", "check_placed", "check_spread", "gap_share", "seen_share", "body_distance",
           "GAP_DISTANCE", "SCAN_CONTENTS_HINT", "THRESHOLDS_FILE", "read_thresholds",
           "MAX_GAP_SHARE", "MIN_PLACEMENT_MARGIN", "MAX_SPREAD_LEFT"]  # noqa: F822 (module __getattr__)

GAP_DISTANCE = 0.03  # m
SEEN_DISTANCE = 0.015  # m: a piece of the fitted surface with a scan point this close was seen
THRESHOLDS_FILE = Path(str(resources.files("jaxbody.inverse") / "scan_thresholds.json"))
_REMEDY = ("restore it (reinstall jaxbody, or in a checkout git checkout jaxbody/inverse/scan_thresholds.json), or "
           "derive it again: python benchmarks/regenerate.py --only scan_thresholds")


_KEYS = ("max_gap_share", "min_placement_margin", "max_spread_left")
_NAMES = ("MAX_GAP_SHARE", "MIN_PLACEMENT_MARGIN", "MAX_SPREAD_LEFT")


def read_thresholds(path: str | Path | None = None) -> tuple[float, float, float]:
    """``(MAX_GAP_SHARE, MIN_PLACEMENT_MARGIN, MAX_SPREAD_LEFT)`` from a file written by
    tools/derive_scan_thresholds.py: a share in (0, 1), a ratio of fit costs above 1 and a ratio of stds in (0, 1).

    path: default THRESHOLDS_FILE (read when called).

    Raises:
        ValueError: the file is missing or unreadable, not JSON, or lacks any of the three values in its range.
    """
    path = THRESHOLDS_FILE if path is None else path
    try:
        data = json.loads(Path(path).read_text())
        raw = [data[k] for k in _KEYS]
        if any(isinstance(v, bool) for v in raw):
            raise TypeError("a value is true or false, not a number")
        values = tuple(float(v) for v in raw)
    except FileNotFoundError:
        raise ValueError(f"the scan thresholds file {path} is missing: {_REMEDY}") from None
    except OSError as e:
        raise ValueError(f"the scan thresholds file {path} could not be read ({e}): {_REMEDY}") from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError, AttributeError) as e:
        raise ValueError(f"the scan thresholds file {path} is not what tools/derive_scan_thresholds.py writes "
                         f"(a JSON object with {', '.join(_KEYS)}; {type(e).__name__}: {e}): "
                         f"{_REMEDY}") from None
    if not 0.0 < values[0] < 1.0:
        raise ValueError(f"the scan thresholds file {path} holds a gap share outside (0, 1): {values[0]!r}: "
                         f"{_REMEDY}")
    if not (np.isfinite(values[1]) and values[1] > 1.0):
        raise ValueError(f"the scan thresholds file {path} holds a placement margin that is not a finite ratio "
                         f"above 1 (of the second-best placement's fit cost to the best's; 1 refuses nothing): "
                         f"{values[1]!r}: {_REMEDY}")
    if not 0.0 < values[2] < 1.0:
        raise ValueError(f"the scan thresholds file {path} holds a spread left outside (0, 1) (the body posterior's "
                         f"std over people's; 1 refuses nothing): {values[2]!r}: {_REMEDY}")
    return values


@functools.lru_cache(maxsize=1)
def _shipped() -> tuple[float, float, float]:
    return read_thresholds()


def __getattr__(name: str) -> float:
    # Read on first use, not on import: the tool that writes the file imports the fit (and so this module), and
    # must run when the file is missing.
    if name in _NAMES:
        return _shipped()[_NAMES.index(name)]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# A scan often holds more than the person: the floor under the feet, a wall behind, a chair or a box. Its points
# land in the body's gaps or pull the fit off the body, and nothing here can tell them from a body that is not one,
# so every refusal of a scan as no body says so (jaxbody.inverse.fit's too).
SCAN_CONTENTS_HINT = ("the scan may hold other things than the body (a floor, a wall, other objects): crop them "
                      "away, leaving only the person, and fit again")


def seen_share(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> float:
    """The share of the body's surface area (vertices (V, 3), faces (F, 3)) within SEEN_DISTANCE of the points."""
    v = np.asarray(vertices, np.float64)
    weight = vertex_areas(v, faces)
    near = cKDTree(np.asarray(points, np.float64)).query(v, distance_upper_bound=SEEN_DISTANCE)[0] < SEEN_DISTANCE
    return float(weight[near].sum() / weight.sum())


def check_placed(margin: float) -> float:
    """Refuse (ScanError) a scan that does not determine the body's placement: ``margin``, the cost of the best
    fit turned by over a quarter turn from the best over the best's (``ScanFit.placement_margin``,
    :func:`jaxbody.inverse.placement.placement_margin`), below MIN_PLACEMENT_MARGIN or NaN (no fit had a finite
    cost). Returns the margin."""
    least = _shipped()[1]
    if not margin >= least:
        why = ("no placement could be fitted" if np.isnan(margin) else
               f"the closest body fits it nearly as well turned by over a quarter turn (that fit's cost is only "
               f"{margin:.3f} times the best's; a scan that places a body reads at least {least:.3f})")
        raise ScanError(f"the scan does not tell where the body stands in it: {why}. A strip of one side or a "
                        "featureless shape reads so: scan more of the person (one whole side from the front or the "
                        f"back, or all round); is it a person, standing? Or {SCAN_CONTENTS_HINT}")
    return margin


def check_spread(spread: float, residual_mm: float | None = None) -> float:
    """Refuse (ScanError) a fit that leaves the body's lengths nearly as uncertain as people vary: ``spread``
    (``ScanFit.spread_left``, :func:`jaxbody.inverse.uncertainty.spread_left`) over MAX_SPREAD_LEFT or NaN;
    ``residual_mm`` (the fit's, named in the message when given). Returns the spread."""
    most = _shipped()[2]
    if not spread <= most:
        left = ("its posterior could not be formed (NaN)" if np.isnan(spread) else
                f"the fitted body's lengths keep {100 * spread:.1f} % of people's spread (the median of the 18; a "
                f"scan that measures a body leaves at most {100 * most:.1f} %)")
        fit = "" if residual_mm is None else f", or fits the body poorly (residual {residual_mm:.1f} mm)"
        raise ScanError(f"the scan does not measure the body: {left}. It shows too little of the person{fit}, or "
                        "it is a strip of one side that placed the body the wrong way round: scan more of the person "
                        "(one whole side from the front or the back, or all round); is it a person, standing, in "
                        "close-fitting clothes? Or " + SCAN_CONTENTS_HINT)
    return spread


def gap_share(points: np.ndarray, vertices: np.ndarray) -> float:
    """The share of points (N, 3) inside the convex hull of vertices (V, 3) and over GAP_DISTANCE from them."""
    v, points = np.asarray(vertices, np.float64), np.asarray(points, np.float64)
    far = cKDTree(v).query(points, distance_upper_bound=GAP_DISTANCE)[0] > GAP_DISTANCE
    if not far.any():  # a body's scan: nothing to locate in the hull (the slow step)
        return 0.0
    inside = Delaunay(v[::3]).find_simplex(points[far]) >= 0  # every 3rd vertex spans the hull's volume well
    return float(inside.sum() / len(points))


def body_distance(model, x: np.ndarray, measured: np.ndarray) -> float:
    """How far (std, :func:`jaxbody.measurements.plausibility.distance`) the fitted body lies from real people:
    the farther of the values it is built from (x, the model's standardized features) and its 19 measured."""
    raw = np.asarray(x, np.float64) * np.asarray(model.feature_std) + np.asarray(model.feature_mean)
    built = distance(model.imputer, raw * np.where(np.arange(len(raw)) == 0, raw**2, 1.0))[0]  # weight: cbrt
    return float(max(built, distance(model.imputer, measured)[0]))


def check_is_body(model, x: np.ndarray, measured: np.ndarray, vertices: np.ndarray, points: np.ndarray) -> float:
    """Refuse (ScanError) a fit whose scan is not a body: x the fitted features, measured its 19 values,
    vertices the fitted body and points the scan, both in the model's frame (metres). Returns the gap share."""
    share, max_gap = gap_share(points, vertices), _shipped()[0]
    if share > max_gap:
        raise ScanError(f"the scan is not a body the model can fit: {100 * share:.1f} % of its points lie in the "
                        f"gaps of the closest body (inside its outline, over {1000 * GAP_DISTANCE:.0f} mm from its "
                        f"surface; a body's scan has at most {100 * max_gap:.1f} % there): is it a person, "
                        f"standing, in close-fitting clothes? Or {SCAN_CONTENTS_HINT}")
    far = body_distance(model, x, measured)
    refuse = plausibility.REFUSE_DISTANCE
    if far > refuse:
        raise ScanError(f"the scan is not a body the model can fit: the closest body lies {far:.1f} std from real "
                        f"people (refused beyond {refuse:g}, the refusal distance of requests, set above every "
                        f"real person it was checked on): is it a person, standing? Or {SCAN_CONTENTS_HINT}")
    return share
