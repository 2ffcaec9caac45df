"""Derive the inverse mode's is-body thresholds on scans no report uses; check them on a second split.

``fit_scan`` refuses a scan that does not determine where the body stands in
it (its second-best distinct placement fits under MIN_PLACEMENT_MARGIN times
the best's cost: a strip of one side, a featureless shape), one that leaves
the body's lengths over MAX_SPREAD_LEFT of people's spread, and one whose
points fill the fitted body's gaps (over MAX_GAP_SHARE of them: an ellipsoid,
a box, a cylinder fitted as a body); ``jaxbody.inverse.is_body`` reads what
this tool writes (``jaxbody/inverse/scan_thresholds.json``). The placement
rule replaced a rule on the share of the surface a scan shows (MIN_SEEN); the
former hand-set values are the check split's reference. They are chosen on
two splits of scans that no table of docs/ reports, each drawn with its own
seed (``--seed`` chooses, ``--seed + 1`` checks):

- bodies: fresh Anny bodies of each sex (``jaxbody.synthesize``), scanned every
  way of ``jaxbody.evaluation.scans``; some of them posed
  (``jaxbody.evaluation.poses``), whole and by one camera; the SPRING release's
  mean of each sex under smooth warps (``jaxbody.evaluation.warps``) drawn with
  the split's seed, whole, back half removed, one camera, two (skipped when
  ``../shared/spring`` is absent: the report says so);
- not bodies: ellipsoids, boxes and elliptic cylinders of a person's size,
  whole and by one camera, fitted by both sexes' models.

Every scan is fitted unjudged (``fit_scan(..., judge=False)``), so each fit's
placement margin, spread left, gap share, seen share and distance from real
people are known. MIN_PLACEMENT_MARGIN is set first, midway between the largest
margin of a wrongly placed body (an Anny body, standing or posed, whose
completed body lies over FAILED_MM from its own vertices at the median: those
have a vertex-to-vertex truth, the fit poses their shoulders, elbows, hips and
knees, and a median that large is a placement, not a shape the model cannot
take) and the smallest margin above it of a body not placed wrongly; with none,
at the smallest margin of a body (below it there is no evidence).
MAX_SPREAD_LEFT (how much of people's spread the fitted scan leaves in the
body's lengths, :func:`jaxbody.inverse.uncertainty.spread_left`) is set the same
way mirrored, between the smallest spread of a wrongly placed body and the
largest below it of a body not placed wrongly: each of the two rules refuses
every wrongly placed body on its own. Of the scans both let through,
MAX_GAP_SHARE is then set between the bodies' largest gap share and the shapes'
smallest (their geometric mean: the shares span decades); where they overlap, in
the middle of the band of values that misjudge the fewest scans, refusing the
fewest bodies among equals; where the two rules let no shape through,
GAP_HEADROOM times the bodies' largest. The check split reports what the chosen
thresholds and the hand-set ones do to scans neither was set on.

    python tools/derive_scan_thresholds.py [--bodies 3] [--seed 500]
    # writes jaxbody/inverse/scan_thresholds.json and docs/scan_thresholds.md
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from jaxbody.data.atomic import atomic_write_bytes
from jaxbody.errors import ScanError
from jaxbody.evaluation.poses import POSES, posed_bodies
from jaxbody.evaluation.scans import KINDS, scan_body
from jaxbody.evaluation.warps import WARPS, warp
from jaxbody.inverse import fit as fit_module
from jaxbody.inverse import is_body
from jaxbody.inverse.fit import fit_scan
from jaxbody.measurements import MEASUREMENT_NAMES
from jaxbody.measurements.measure import measure_batch
from jaxbody.measurements.plausibility import REFUSE_DISTANCE
from jaxbody.model.file import load_model

ROOT = Path(__file__).resolve().parents[1]
SEXES = ("female", "male")
# Median vertex error of a wrongly placed body: several times a placed fit's (docs/inverse.md). The median, as a scan
# without the arms leaves them to the prior and centimetres off on a placed fit, while a wrong placement (turned,
# upside down, slid along the body) moves most of the body.
FAILED_MM = 20.0
SPRING_KINDS = ("whole", "back half removed", "single view", "two views")
SHAPE_KINDS = ("whole", "single view")
POSED_KINDS = ("whole", "single view")
SHAPES = ("ellipsoid", "box", "cylinder")
MAX_UNPLACED = 0.25  # most of the rightly fitted bodies the placement or spread rule may refuse before giving up
# Where the placement and spread rules refuse every shape, the gap threshold is set this many times above the bodies'
# largest share: bodies from outside the model (SPRING warps, posed ones) read near the top of the bodies' range, and
# a cut in the middle of the band the shapes overlap (the rule before) refused one of a split's bodies and an unseen
# warp of the SPRING male mean (1.4 % against 1.38 %).
GAP_HEADROOM = 2.0
#: The rules fit_scan used before this tool chose them, set by hand on the model's own held-out bodies and the SPRING
#: mean female: MAX_GAP_SHARE and a share of the surface seen (MIN_SEEN), the check split's reference.
HAND_SET = (0.025, ("seen", 0.30))


def shape_mesh(name: str, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A person-sized solid standing on z = 0 (width 0.30-0.55 m, depth 0.20-0.35 m, height 1.5-1.9 m)."""
    import trimesh

    w, d, h = rng.uniform(0.30, 0.55), rng.uniform(0.20, 0.35), rng.uniform(1.5, 1.9)
    if name == "ellipsoid":
        m = trimesh.creation.icosphere(subdivisions=5)
        v, f = m.vertices * [w / 2, d / 2, h / 2], m.faces
    elif name == "box":
        m = trimesh.creation.box((w, d, h))
        v, f = m.vertices, m.faces
    else:
        m = trimesh.creation.cylinder(radius=0.5, height=h, sections=96)
        v, f = m.vertices * [w, d, 1.0], m.faces
    v, f = trimesh.remesh.subdivide_to_size(v, f, max_edge=0.03)  # small triangles, as a scanner's mesh has
    return v + [0, 0, h / 2], f


def fit_record(model, v, f, kind, rng, group, *, shares=None, truth=None) -> dict:
    """One scan of the mesh (V, 3) metres fitted unjudged: its shares and distance, and its errors where known
    (the 19 values against ``truth`` (19,); the vertices where the mesh has the model's topology)."""
    shares = np.zeros((2, len(v))) if shares is None else shares
    scan = scan_body(v, f, kind, rng, arm_shares=shares)
    rec = {"group": group, "sex": model.sex, "kind": kind}
    t0 = time.perf_counter()
    try:
        fit = fit_scan(model, scan["points"], faces=scan["faces"], throw=False, judge=False)
    except ScanError as e:  # the fitted body does not fit the points at all (or clutter removal left too few)
        return rec | {"refused": str(e)}
    rec |= {"gap": fit.gap_share, "seen": fit.seen_share, "margin": fit.placement_margin,
            "spread": fit.spread_left, "distance": fit.body_distance, "residual_mm": fit.residual_mm,
            "converged": fit.converged, "seconds": time.perf_counter() - t0}
    if truth is not None:
        est = np.array([fit.measurements[k] for k in MEASUREMENT_NAMES])
        rec["length_mae"] = float(np.abs(est - truth)[1:].mean())
    if v.shape == fit.vertices.shape:
        back = (fit.vertices - scan["translation"]) @ scan["rotation"]  # into the body's own frame
        d = np.linalg.norm(back - v, axis=1) * 1000
        rec |= {"vertex_mm": float(d.mean()), "vertex_median_mm": float(np.median(d))}
    return rec


def split_records(seed: int, n: int, spring: Path) -> list[dict]:
    """Every fit of one split (seed): Anny bodies every way, posed ones, SPRING warps, shapes."""
    from jaxbody.data.mesh_io import read_obj
    from jaxbody.data.synth import synthesize

    rng, out = np.random.default_rng(seed), []
    models = {sex: load_model(sex=sex) for sex in SEXES}

    def add(rec):
        out.append(rec)
        keys = ("gap", "seen", "margin", "spread", "distance", "length_mae", "vertex_median_mm")
        shown = ", ".join(f"{k} {rec[k]:.3g}" for k in keys if k in rec)
        print(f"  seed {seed} {rec['sex']} {rec['group']} {rec['kind']}: {shown or rec['refused'][:80]}", flush=True)

    for sex, model in models.items():
        people = synthesize(sex, n, seed=seed, progress=False)
        truth = np.asarray(measure_batch(model.definition, people.vertices))
        for kind in KINDS:
            for v, t in zip(people.vertices.astype(np.float64), truth):
                add(fit_record(model, v, people.faces, kind, rng, "Anny body", shares=np.asarray(model.arm_shares),
                               truth=t))
        for pose in POSES:
            for v in posed_bodies(people.parameters[: max(1, n // 3)], pose):
                for kind in POSED_KINDS:
                    add(fit_record(model, v, people.faces, kind, rng, f"Anny body, {pose}"))
        mean = spring / f"{sex}_mean.obj"
        if mean.exists():
            v, f = read_obj(mean)
            for name in WARPS:
                body = warp(np.asarray(v, np.float64), name, rng)
                for kind in SPRING_KINDS:
                    add(fit_record(model, body, np.asarray(f), kind, rng, "SPRING mean, warped"))
        for name in SHAPES:
            v, f = shape_mesh(name, rng)
            for kind in SHAPE_KINDS:
                add(fit_record(model, v, f, kind, rng, f"{name} (not a body)"))
    return out


def _is_shape(r) -> bool:
    return r["group"].endswith("(not a body)")


def _failed(r) -> bool:
    """A wrong placement: an Anny body, standing or posed (the fit poses its shoulders, elbows, hips and knees),
    completed over FAILED_MM off at the median."""
    return r["group"].startswith("Anny body") and r.get("vertex_median_mm", 0.0) > FAILED_MM


def choose(records) -> tuple[float, float, float, str]:
    """(MAX_GAP_SHARE, MIN_PLACEMENT_MARGIN, MAX_SPREAD_LEFT, how the gap threshold was set) from the records of
    the choosing split.

    The placement margin and the spread first, each refusing every wrongly placed body on its own (a second line:
    a strip can read a clear margin placed wrongly); the gap threshold then judges the scans those two let through
    (a strip placed wrongly can fill a body's gaps, but is refused for its placement); fit_scan judges in the same
    order."""
    fitted = [r for r in records if "gap" in r]
    good = [r for r in fitted if not _is_shape(r) and not _failed(r)]
    if not good:
        raise SystemExit("the choosing split fitted no body rightly: nothing to set the thresholds on")
    least, most = _choose_margin(fitted), _choose_spread(fitted)
    refused = np.mean([r["margin"] < least or r["spread"] > most for r in good])
    if refused > MAX_UNPLACED:  # each rule within it, yet together over it
        raise SystemExit(f"the placement and spread rules together would refuse {100 * refused:.0f} % of the rightly "
                         f"fitted bodies (at most {100 * MAX_UNPLACED:.0f} %): they cannot tell these placements apart")
    passed = [r for r in fitted if r["margin"] >= least and r["spread"] <= most]
    bodies = np.array([r["gap"] for r in passed if not _is_shape(r) and not _failed(r)])
    shapes = np.array([r["gap"] for r in passed if _is_shape(r)])
    if not len(shapes):
        if not any(_is_shape(r) for r in fitted):
            raise SystemExit("the choosing split fitted no shape: nothing to set the gap threshold on (draw more "
                             "shapes)")
        top = float(bodies.max()) if len(bodies) else 0.0
        if not 0.0 < GAP_HEADROOM * top < 1.0:
            raise SystemExit(f"the bodies' largest gap share is {100 * top:.2f} %: no threshold above it by "
                             f"{GAP_HEADROOM:g} times is a share in (0, 1)")
        return GAP_HEADROOM * top, least, most, (
            f"above the bodies (the placement and spread rules refusing every shape, none is left to set it "
            f"against): {GAP_HEADROOM:g} times the bodies' largest share ({100 * top:.2f} %), a margin for bodies "
            "from outside the split, which read near the top of the bodies' range")
    on = "of the scans the placement and spread rules let through"
    top, low = bodies.max(), shapes.min()
    if top < low:
        gap = float(np.sqrt(max(top, low / 100) * low))
        return gap, least, most, (f"separated ({on}): the geometric mean of the bodies' largest share "
                                  f"({100 * top:.2f} %, or a hundredth of the shapes' smallest if less) and the "
                                  f"shapes' smallest ({100 * low:.2f} %)")
    values = np.unique(np.concatenate([bodies, shapes]))
    if len(values) < 2:
        raise SystemExit(f"every scan the placement and spread rules let through reads a gap share of "
                         f"{100 * top:.2f} %: it cannot tell bodies from shapes")
    cuts = (values[1:] + values[:-1]) / 2
    # The fewest scans misjudged; of those cuts, the ones refusing the fewest bodies; of the band of shares they
    # span, its middle (geometric, as above): a margin on both sides, not the band's lowest end.
    cost = [((bodies > c).sum() + (shapes <= c).sum(), (bodies > c).sum()) for c in cuts]
    tied = [i for i in range(len(cuts)) if cost[i] == min(cost)]
    best = tied[0]
    gap = float(np.sqrt(values[tied[0]] * values[tied[-1] + 1])) if values[tied[0]] > 0 else float(cuts[best])
    return gap, least, most, (
        f"overlapping ({on}): bodies up to {100 * top:.2f} %, shapes from {100 * low:.2f} %; the middle of the "
        f"band of cuts misjudging the fewest scans ({cost[best][0]} of {len(bodies) + len(shapes)}; "
        f"{cost[best][1]} of them bodies)")


def _choose_margin(fitted) -> float:
    """MIN_PLACEMENT_MARGIN: midway between the largest margin of a wrongly placed body and the smallest above it
    of a body not placed wrongly (rounded up to a hundredth, never past that body); with none placed wrongly, the
    smallest margin of a body (below it there is no evidence)."""
    failed = [r["margin"] for r in fitted if _failed(r)]
    good = np.array([r["margin"] for r in fitted if not _is_shape(r) and not _failed(r)])
    if failed and not np.isfinite(max(failed)):
        raise SystemExit("a wrongly placed body read no alternative placement (an infinite margin): no placement "
                         "margin refuses it")
    finite = good[np.isfinite(good)]
    if failed:  # midway to the next body placed rightly: a margin on both sides, as for the gap share
        above = finite[finite > max(failed)]
        least = (min(float(np.ceil(100 * (max(failed) + above.min()) / 2 - 1e-9) / 100), float(above.min()))
                 if len(above) else float(np.ceil(100 * max(failed) + 1e-9) / 100))  # else just above it
    else:
        least = float(np.floor(100 * finite.min()) / 100) if len(finite) else 1.0
    if least <= 1.0:
        raise SystemExit(f"the placement margin would be {least:.3f}, which refuses nothing (every margin is at "
                         "least 1): a body placed rightly read a tie")
    if np.mean(good < least) > MAX_UNPLACED:
        raise SystemExit(f"a wrongly placed body read a placement margin of {max(failed):.2f}: refusing below that "
                         f"would refuse {100 * np.mean(good < least):.0f} % of the rightly fitted bodies (at most "
                         f"{100 * MAX_UNPLACED:.0f} %): the placement margin cannot tell these placements apart")
    return least


def _choose_spread(fitted) -> float:
    """MAX_SPREAD_LEFT, as the margin mirrored: midway between the smallest spread left by a wrongly placed body and
    the largest below it of a body not placed wrongly (rounded down to a thousandth, never below that body); with
    none placed wrongly, the largest spread of a body (above it there is no evidence)."""
    failed = [r["spread"] for r in fitted if _failed(r)]
    good = np.array([r["spread"] for r in fitted if not _is_shape(r) and not _failed(r)])
    if not np.isfinite(good).all() or (failed and not np.isfinite(failed).all()):
        raise SystemExit("a fit read no spread (its posterior could not be formed): look at it before choosing")
    if failed:
        below = good[good < min(failed)]
        if not len(below):
            raise SystemExit(f"a wrongly placed body left {min(failed):.3f} of people's spread, no more than any body "
                             "placed rightly: the spread left cannot tell these placements apart")
        most = max(float(np.floor(1000 * (min(failed) + below.max()) / 2 + 1e-9) / 1000), float(below.max()))
    else:
        most = float(np.ceil(1000 * good.max()) / 1000)
    if not 0.0 < most < 1.0:
        raise SystemExit(f"the spread threshold would be {most:.3f}, outside (0, 1): a wrongly placed body left "
                         "none of people's spread, or a body placed rightly all of it")
    if np.mean(good > most) > MAX_UNPLACED:
        raise SystemExit(f"a wrongly placed body left {min(failed):.3f} of people's spread: refusing above that "
                         f"would refuse {100 * np.mean(good > most):.0f} % of the rightly fitted bodies (at most "
                         f"{100 * MAX_UNPLACED:.0f} %): the spread left cannot tell these placements apart")
    return most


def _placed(r, rule) -> bool:
    """Whether the placement rule (key, threshold) lets a fit through: the margin (chosen) or the seen share
    (the former hand-set rule), each refusing below its threshold."""
    key, least = rule
    return r[key] >= least


def _spread_ok(r, spread) -> bool:
    return spread is None or r["spread"] <= spread


def _accepts(r, gap, rule, spread=None) -> bool:
    return _placed(r, rule) and _spread_ok(r, spread) and r["gap"] <= gap and r["distance"] <= REFUSE_DISTANCE


def verdicts(records, gap: float, rule: tuple[str, float], spread: float | None = None) -> dict:
    """Counts of what the thresholds do to a split's fits: the rightly fitted bodies, which every rule should
    accept; the wrongly placed ones and the shapes, which some rule should refuse. rule: the placement rule,
    ("margin", MIN_PLACEMENT_MARGIN) or the former hand-set ("seen", 0.30) (HAND_SET); spread: MAX_SPREAD_LEFT,
    None for no spread rule (the hand-set rules had none)."""
    fitted = [r for r in records if "gap" in r]
    right = [r for r in fitted if not _is_shape(r) and not _failed(r)]  # SPRING ones are not judged
    wrong = [r for r in fitted if _failed(r)]
    shapes = [r for r in fitted if _is_shape(r)]
    return {
        "bodies not placed wrongly": len(right),
        "of those, refused as no body (gaps)": sum(r["gap"] > gap for r in right),
        "of those, refused by the placement rule": sum(not _placed(r, rule) for r in right),
        "of those, refused by the spread rule": sum(not _spread_ok(r, spread) for r in right),
        "of those, refused as far from real people": sum(r["distance"] > REFUSE_DISTANCE for r in right),
        f"bodies placed wrongly (Anny bodies, over {FAILED_MM:g} mm at the median)": len(wrong),
        "of those, refused by the placement rule (wrongly placed)": sum(not _placed(r, rule) for r in wrong),
        "of those, refused by the spread rule (wrongly placed)": sum(not _spread_ok(r, spread) for r in wrong),
        "of those, accepted by every rule": sum(_accepts(r, gap, rule, spread) for r in wrong),
        "shapes fitted": len(shapes),
        "of those, refused by the placement rule (shapes)": sum(not _placed(r, rule) for r in shapes),
        "of those, refused by the spread rule (shapes)": sum(not _spread_ok(r, spread) for r in shapes),
        "of those, let through by the gap rule": sum(r["gap"] <= gap for r in shapes),
        "of those, accepted by every rule as bodies": sum(_accepts(r, gap, rule, spread) for r in shapes),
        "scans refused before these checks (the body does not fit the points)": sum("gap" not in r for r in records),
    }


def _accepted_shapes(records, gap, rule, spread=None) -> str:
    """Which shapes every rule accepts, as 'kind (sex)' items, or 'none'."""
    hits = [f"{r['group'].split(' (')[0]}, {r['kind']} ({r['sex']} model)" for r in records if _is_shape(r)
            and "gap" in r and _accepts(r, gap, rule, spread)]
    return "; ".join(hits) or "none"


def _fresh_anny(records) -> str:
    """The length-average error of whole scans of fresh Anny bodies: median and range (mm)."""
    mae = [r["length_mae"] for r in records if r["group"] == "Anny body" and r["kind"] == "whole" and "length_mae" in r]
    return f"{np.median(mae):.1f} mm (from {min(mae):.1f} to {max(mae):.1f}, {len(mae)} bodies)" if mae else "-"


def _rows(records) -> list[str]:
    lines = ["| scans | kind | fitted | placement margin, min / median | spread left, median / max | gap share, max "
             "(%) | seen share, min / median (%) | length MAE, median / max (mm) | vertex error, mean: median / max "
             "(mm) | wrongly placed | distance from real people, max (std) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    keys = list(dict.fromkeys((r["group"], r["kind"]) for r in records))
    for group, kind in keys:
        rs = [r for r in records if (r["group"], r["kind"]) == (group, kind)]
        ok = [r for r in rs if "gap" in r]
        if not ok:
            lines.append(f"| {group} | {kind} | 0/{len(rs)} | | | | | | | | |")
            continue
        seen = np.array([r["seen"] for r in ok]) * 100
        mae = [r["length_mae"] for r in ok if "length_mae" in r]
        vert = [r["vertex_mm"] for r in ok if "vertex_mm" in r]
        err, verr = (f"{np.median(x):.1f} / {max(x):.1f}" if x else "-" for x in (mae, vert))
        bad = sum(_failed(r) for r in ok) if group.startswith("Anny body") else "-"
        margin, spread = np.array([r["margin"] for r in ok]), np.array([r["spread"] for r in ok])
        lines.append(f"| {group} | {kind} | {len(ok)}/{len(rs)} | {margin.min():.2f} / {np.median(margin):.2f} | "
                     f"{np.median(spread):.3f} / {spread.max():.3f} | {100 * max(r['gap'] for r in ok):.2f} | "
                     f"{seen.min():.0f} / {np.median(seen):.0f} | {err} | {verr} | {bad} | "
                     f"{max(r['distance'] for r in ok):.1f} |")
    return lines


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bodies", type=int, default=3, help="fresh Anny bodies a sex and split")
    ap.add_argument("--seed", type=int, default=500, help="the choosing split's seed; the checking split's is +1")
    ap.add_argument("--spring-dir", default=str(ROOT.parent / "shared" / "spring"))
    ap.add_argument("--doc", default=str(ROOT / "docs" / "scan_thresholds.md"))
    ap.add_argument("--out", default=str(is_body.THRESHOLDS_FILE), help="the thresholds file is_body reads")
    ap.add_argument("--records", help="also write every fit's record (both splits) to this JSON file, for study")
    args = ap.parse_args()
    spring = Path(args.spring_dir)
    t0 = time.perf_counter()
    picked = split_records(args.seed, args.bodies, spring)
    gap, least, most, how = choose(picked)
    print(f"chosen: MAX_GAP_SHARE {gap:.4f} ({how}), MIN_PLACEMENT_MARGIN {least:.2f}, MAX_SPREAD_LEFT {most:.3f}",
          flush=True)
    checked = split_records(args.seed + 1, args.bodies, spring)
    if args.records:
        records = {"picked": picked, "checked": checked}
        atomic_write_bytes(args.records, json.dumps(records, indent=0, default=float).encode())
    write_thresholds(args.out, gap, least, most, how, args.seed, args.bodies)  # first: the doc says this run wrote it
    _write_doc(Path(args.doc), args, picked, checked, (gap, least, most, how), spring.exists(),
               time.perf_counter() - t0)


def write_thresholds(path, gap: float, least: float, most: float, how: str, seed: int, bodies: int) -> None:
    """Write the choice where ``jaxbody.inverse.is_body`` reads it, and read it back as fit_scan will."""
    record = {"max_gap_share": gap, "min_placement_margin": least, "max_spread_left": most, "gap_rule": how,
              "chosen_on_seed": seed, "checked_on_seed": seed + 1, "fresh_anny_bodies_per_sex": bodies,
              "generated_by": "python tools/derive_scan_thresholds.py (docs/scan_thresholds.md)"}
    atomic_write_bytes(path, (json.dumps(record, indent=1, allow_nan=False) + "\n").encode())
    if is_body.read_thresholds(path) != (gap, least, most):
        raise SystemExit(f"{path} does not read back as written")


def _write_doc(path, args, picked, checked, chosen, has_spring, seconds):
    gap, least, most, how = chosen
    rule, (hand_gap, hand_rule) = ("margin", least), HAND_SET
    a, b = verdicts(picked, gap, rule, most), verdicts(checked, gap, rule, most)
    c = verdicts(checked, hand_gap, hand_rule)
    accepted = _accepted_shapes(picked + checked, gap, rule, most)
    lines = [
        "# The inverse mode's is-body thresholds", "",
        f"Generated by `python tools/derive_scan_thresholds.py --bodies {args.bodies} --seed {args.seed}` (one run, "
        f"{seconds / 60:.0f} min on this {os.cpu_count()}-core CPU). Every scan below was fitted unjudged "
        "(`fit_scan(..., judge=False)`). "
        f"The Anny bodies (seeds {args.seed} and {args.seed + 1} of `jaxbody.synthesize`) and the shapes are in no "
        "other report; the SPRING warps are of the same two release means that `docs/inverse_spring.md` scans "
        "(other warps of them: its seeds 0 and 100, these this script's), so they are not independent of that "
        "report's subjects, nor between this script's two splits.", "",
        f"**Chosen here and used**: `fit_scan` reads them from `jaxbody/inverse/scan_thresholds.json`, which this "
        f"run wrote (`jaxbody.inverse.is_body`), and judges in the order they are chosen in: the placement, the "
        f"spread, then gaps and the distance from real people. Before, the rules were set by hand: MAX_GAP_SHARE "
        f"{100 * hand_gap:.2f} %, and a share of the fitted body's surface seen of at least "
        f"{100 * hand_rule[1]:.0f} % (MIN_SEEN) where the placement rule now stands (the last column).", "",
        f"- **MIN_PLACEMENT_MARGIN = {least:.2f}**: the fit tries up to {fit_module.SHORTLIST} distinct placements "
        "(starts turned by more than a quarter turn from each other) with shape; a scan whose best fit turned by "
        "over a quarter turn from the best one costs under this many times the best's could be the body placed "
        "either way and is refused (a margin of inf: every start settled on one placement). Chosen on the "
        f"split of seed {args.seed}: midway between the largest margin of a wrongly placed body (an Anny body, "
        f"standing or posed, whose completed body lies over {FAILED_MM:g} mm from its vertices at the median) and "
        "the next "
        "margin of a body not placed wrongly, or with none the smallest margin of a body. The rule is the fit's "
        "own evidence, the same for every kind of scan; the share of the surface seen is no longer judged.",
        f"- **MAX_SPREAD_LEFT = {most:.3f}**: after the full fit, a scan that leaves the body's lengths over this "
        "share of people's spread (per length the body posterior's std, with the fit's own residual, over the "
        "population's; the median over the 18 lengths: `jaxbody.inverse.uncertainty.spread_left`) does not measure "
        "the body and is refused. A strip fitted as the wrong side of a body fits its points worse and shows too "
        "little, so it leaves more; a margin alone let one such strip through before. Chosen on the same split as "
        "the margin, mirrored: midway between the smallest spread of a wrongly placed body and the largest below "
        "it of a body not placed wrongly, or with none the largest spread of a body. It grows with the fit's "
        "residual (the SPRING warps, another body model, read the most), so a scan much noisier than these nears "
        "it.",
        f"- **MAX_GAP_SHARE = {100 * gap:.2f} %** of the scan's points in the fitted body's gaps (inside its hull, "
        f"over {1000 * is_body.GAP_DISTANCE:.0f} mm from its surface), set on the same split: {how}.", "",
        f"| | chosen, on seed {args.seed} | chosen, checked on seed {args.seed + 1} | hand-set before, on seed "
        f"{args.seed + 1} |", "|---|---|---|---|",
        *[f"| {k} | {a[k]} | {b[k]} | {c[k]} |" for k in a], "",
        f"Shapes every rule accepts as bodies (both splits): {accepted}."
        + (" The placement margin and the gap share do not tell these from a body." if accepted != "none" else ""),
        "",
        "The fresh Anny bodies (drawn by `jaxbody.synthesize` from Anny's own distribution, not the calibrated "
        "population the models learned) are fitted from whole scans with a length-average error of "
        f"{_fresh_anny(picked + checked)}; `docs/inverse.md` has the model's own held-out bodies.", "",
    ]
    if not has_spring:
        lines += ["`../shared/spring` was absent: no warped SPRING means were scanned (run beside a checkout "
                  "that has it to include them).", ""]
    lines += [f"The refusal distance ({REFUSE_DISTANCE:g} std from real people, set with the requests' refusal in "
              "`jaxbody.measurements.plausibility`) is the fourth rule; the last column shows it on these fits.", "",
              f"## Chosen on: seed {args.seed}", "", *_rows(picked), "",
              f"## Checked on: seed {args.seed + 1}", "", *_rows(checked), ""]
    path.write_text("\n".join(lines))


if __name__ == "__main__":
    main()
