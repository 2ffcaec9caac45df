"""Inverse-mode evaluation: measurements and a complete body from every kind of partial scan.

For each sex, held-out bodies of the default model (never trained on) are
scanned by `jaxbody.evaluation.scans` (whole; back half removed; one depth
camera; two; arms removed; head and feet removed; 12.5 % of the surface as
points and as a mesh with its faces), with 2 mm noise, a random turn about the
vertical and a random shift, and fitted by `fit_scan`. Reports the MAE of the
recovered measurements, the vertex error of the completed body, how often the
truth lies within the reported 2 std, and the time per fit. Writes
docs/inverse.md.

    python benchmarks/inverse_fit.py [--bodies 10] [--calibration-bodies 6] [--calibrate]

--calibrate first fits the uncertainty's kappa and floors (`jaxbody.inverse.uncertainty`)
on other held-out bodies (the ones after the evaluation's) and writes
jaxbody/inverse/calibration.npz; the evaluation then uses it.

History (what earlier runs found; the report itself holds only this run's numbers):
- Session 2: scans were the mesh's vertices (crowded on the face, hands and feet); now an even surface sample.
- Session 3: residual shape modes instead of 24 Laplacian modes (whole 5.77 -> 1.60 mm); arm rotation about the
  shoulders. With arms removed that rotation was held only by its prior (12.99 mm, vertex p95 435 mm).
- Session 8: the scan kinds of issue 16; fits 25-54 s -> ~4 s (closed-form Jacobian, normal equations, a few
  steps a round, fixed padded shapes); a stiff arm prior where the scan has no arm points; the uncertainty a
  posterior plus a calibrated floor (was the Gauss-Newton covariance alone: 52-94 % within 2 std).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from jaxbody.errors import ConvergenceError, ScanError
from jaxbody.evaluation.experiments import test_split
from jaxbody.evaluation.poses import POSES, posed_bodies, rig_posed
from jaxbody.evaluation.scans import KINDS, scan_body
from jaxbody.inverse.fit import fit_scan
from jaxbody.inverse.is_body import MAX_SPREAD_LEFT, MIN_PLACEMENT_MARGIN
from jaxbody.inverse.uncertainty import CALIBRATION_FILE, calibration, measurement_std, mismatch
from jaxbody.measurements import MEASUREMENT_NAMES
from jaxbody.measurements.measure import measure_batch
from jaxbody.model.file import load_model
from jaxbody.training.pipeline import config_dataset, load_config

ROOT = Path(__file__).resolve().parents[1]
KAPPAS = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0)
TARGET = 0.95  # share within 2 std the calibration aims at
REFUSALS: dict = {}  # (label, kind) -> the refusals' messages


def fits(model, bodies, truth, kinds, rng, label, *, shares=None, faces=None, surface=None):
    """{kind: [record]} over the bodies; a record holds the errors, the fit's terms and its figures.

    bodies (n, V, 3) are scanned; truth (n, 19) their measurements. ``faces`` and
    ``shares`` default to the model's (another topology brings its own); with
    ``surface`` (dense points on the scanned body) the vertex error is the distance
    to it instead of to the vertices (no correspondence).
    """
    faces = np.asarray(model.faces) if faces is None else faces
    shares = np.asarray(model.arm_shares) if shares is None else shares
    out = {k: [] for k in kinds}
    for kind in kinds:
        for i, v in enumerate(bodies):
            scan = scan_body(v, faces, kind, rng, arm_shares=shares)
            t0 = time.perf_counter()
            try:
                fit = fit_scan(model, scan["points"], faces=scan["faces"])
            except (ScanError, ConvergenceError) as e:
                print(f"  {label} {kind}, body {i}: not fitted ({e})", flush=True)
                REFUSALS.setdefault((label, kind), []).append(str(e))
                out[kind].append(None)
                continue
            seconds = time.perf_counter() - t0
            est = np.array([fit.measurements[k] for k in MEASUREMENT_NAMES])
            back = (fit.vertices - scan["translation"]) @ scan["rotation"]  # into the body's own frame
            if surface is None:
                d = np.linalg.norm(back - v, axis=1) * 1000
            else:
                d = cKDTree(surface).query(back)[0] * 1000
            out[kind].append({"error": est - truth[i], "terms": fit.posterior_terms, "share": scan["share"],
                              "std": np.array([fit.uncertainty[k] for k in MEASUREMENT_NAMES]),
                              "vertex": (d.mean(), np.percentile(d, 95)), "seconds": seconds,
                              "residual": fit.residual_mm})
        ok = [r for r in out[kind] if r]
        if ok:
            print(f"  {label} {kind}: {len(ok)}/{len(bodies)} fitted, length MAE "
                  f"{np.mean([np.abs(r['error'][1:]).mean() for r in ok]):.2f} mm, "
                  f"{np.mean([r['seconds'] for r in ok]):.1f} s a fit", flush=True)
    return out


def _smallest(err, base, scale, grid):
    """The smallest g of grid with TARGET of err within 2 sqrt(base^2 + (g scale)^2) (the last if none)."""
    for g in grid:
        if np.mean(err <= 2 * np.sqrt(base**2 + (g * scale) ** 2)) >= TARGET:
            return g
    return grid[-1]


def calibrate(records):
    """(kappa, floors (19,), unseen terms (19,)) from the calibration fits (refusals carry no std).

    Per kappa, per measurement: the floor is the smallest that holds TARGET of the errors within 2 std
    where the scan saw (almost) all of the measurement's path, the unseen term the smallest that does so
    where it did not; kappa is the one whose worst scan kind is closest to TARGET.
    """
    fitted = {k: [r for r in rs if r] for k, rs in records.items() if any(rs)}
    grid = np.concatenate([[0.0], np.geomspace(1e-2, 500.0, 600)])
    best = None
    for kappa in KAPPAS:
        zero = np.zeros(19)
        post = {k: np.array([measurement_std(r["terms"], kappa, zero, zero) for r in rs]) for k, rs in fitted.items()}
        err = {k: np.array([np.abs(r["error"]) for r in rs]) for k, rs in fitted.items()}
        unseen = {k: np.array([r["terms"][3] for r in rs]) for k, rs in fitted.items()}
        p, e, u = (np.concatenate(list(d.values())) for d in (post, err, unseen))
        floor, term = np.zeros(19), np.zeros(19)
        for m in range(19):
            seen = u[:, m] < 0.1
            if seen.any():
                floor[m] = _smallest(e[seen, m], p[seen, m], 1.0, grid)
            if (~seen).any():
                base = np.sqrt(p[~seen, m] ** 2 + floor[m] ** 2)
                term[m] = _smallest(e[~seen, m], base, u[~seen, m], grid)
        std = {k: np.sqrt(post[k] ** 2 + floor**2 + (term * unseen[k]) ** 2) for k in post}
        worst = max(abs(np.mean(err[k] <= 2 * std[k]) - TARGET) for k in post)
        if best is None or worst < best[0]:
            best = (worst, kappa, floor, term)
    return best[1:]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bodies", type=int, default=10)
    ap.add_argument("--calibration-bodies", type=int, default=6)
    ap.add_argument("--calibrate", action="store_true")
    ap.add_argument("--sexes", default="female,male")
    ap.add_argument("--pose-bodies", type=int, default=5, help="bodies fitted in each other pose")
    ap.add_argument("--spring-dir", default=str(ROOT.parent / "shared" / "spring"))
    ap.add_argument("--kinds", default=";".join(KINDS), help="scan kinds, separated by ';'")
    args = ap.parse_args()
    kinds = [k for k in KINDS if k in args.kinds.split(";")]
    cfg = load_config("default")
    rng = np.random.default_rng(0)
    results, calibrated, outside = {}, {}, {}
    for sex in args.sexes.split(","):
        model = load_model(sex=sex)
        test = test_split(model, config_dataset(cfg, sex, progress=False)[0])
        n, c = args.bodies, args.calibration_bodies
        if len(test.vertices) < n + c:
            raise SystemExit(f"the {sex} model holds out {len(test.vertices)} bodies; {n} + {c} asked")
        bodies = test.vertices[: n + c].astype(np.float64)
        truth = np.asarray(measure_batch(model.definition, test.vertices[: n + c]))
        fits(model, bodies[:1], truth[:1], ["whole"], np.random.default_rng(99), f"{sex} warm-up")
        if args.calibrate:
            cal = fits(model, bodies[n:], truth[n:], kinds, rng, f"{sex} calibration")
            calibrated[sex] = calibrate(cal)
            _write_calibration(calibrated)
            print(f"  {sex}: kappa {calibrated[sex][0]:g}, floors {np.round(calibrated[sex][1], 1).tolist()}, "
                  f"unseen terms {np.round(calibrated[sex][2], 1).tolist()}")
        results[sex] = fits(model, bodies[:n], truth[:n], kinds, rng, sex)
        # Other poses: the same people's Anny bodies posed by Anny's own code; the truth is the same body in the
        # rest pose (the dataset's vertices carry the real-people correction, which Anny's posing does not), and
        # that body unposed is fitted too, so the pose's own cost shows.
        people = test.parameters[: args.pose_bodies]
        anny_rest = posed_bodies(people, None)
        rest = np.asarray(measure_batch(model.definition, anny_rest.astype(np.float32)))
        gap = np.abs(truth[: args.pose_bodies] - rest)[:, 1:].mean(0)  # what the correction moves, per length
        POSE_FACTS[sex] = {"correction": (float(gap.max()), MEASUREMENT_NAMES[1 + int(gap.argmax())])}
        for pose in (None, *POSES):
            what = f"Anny's own body, {pose or 'rest pose'}"
            posed = anny_rest if pose is None else posed_bodies(people, pose)
            if pose is not None:  # the rig's posing of the same bodies against Anny's own, a translation aside
                d = rig_posed(anny_rest, pose) - posed
                d = np.linalg.norm(d - d.mean(1, keepdims=True), axis=2) * 1000
                POSE_FACTS[sex].setdefault("rig_p99", []).append(float(np.percentile(d, 99)))
            outside[(sex, what)] = fits(model, posed, rest, ["whole", "single view"], rng, f"{sex} {what}")
        # The held-out bodies themselves (the correction included) posed through the shipped rig, as the fit poses.
        for pose in POSES:
            what = f"held-out body, {pose} (the rig)"
            outside[(sex, what)] = fits(model, rig_posed(bodies[: args.pose_bodies], pose), truth[: args.pose_bodies],
                                        ["whole"], rng, f"{sex} {what}")
    spring = Path(args.spring_dir) / "female_mean.obj"
    if "female" in args.sexes.split(",") and spring.exists():
        outside[("female", "SPRING mean female")] = _spring_fits(spring, rng)
    _report(results, kinds, args, outside)


POSE_FACTS: dict = {}  # per sex: how far the correction moves the posed people's lengths, the rig's agreement


def _spring_fits(path, rng):
    """The SPRING mean female (another body model's mesh and pose), scanned three ways; truth its own paths."""
    from jaxbody.data.mesh_io import read_obj
    from jaxbody.inverse.scan import surface_points
    from jaxbody.measurements import load_definition, measure

    v, f = read_obj(path)
    v = np.asarray(v, np.float64)
    own = np.asarray(measure(load_definition(path.parent / "body_control_points.txt", mesh=(v, f)),
                             v.astype(np.float32)))
    model = load_model(sex="female")
    dense = surface_points(v, f, 400_000, np.random.default_rng(1))
    return fits(model, v[None], own[None], ["whole", "back half removed", "single view"], rng,
                "SPRING mean female", faces=np.asarray(f), shares=np.zeros((2, len(v))), surface=dense)


def _write_calibration(calibrated):
    import io

    from jaxbody.data.atomic import atomic_write_bytes

    arrays = {}
    if CALIBRATION_FILE.exists():
        with np.load(CALIBRATION_FILE) as f:
            arrays = dict(f)
    for sex, (kappa, floor, term) in calibrated.items():
        arrays[f"kappa_{sex}"], arrays[f"floor_{sex}"] = np.float64(kappa), np.asarray(floor, np.float64)
        arrays[f"unseen_{sex}"] = np.asarray(term, np.float64)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    atomic_write_bytes(CALIBRATION_FILE, buffer.getvalue())


# The Anny definition is the SPRING release's control points carried onto Anny but for these
# three (docs/definition_transfer.md): on the SPRING mesh they measure other paths.
NOT_CARRIED = ("wrist", "neck_shoulder_elbow_wrist", "shoulder_to_midhand")


def _outside_rows(outside):
    lines = ["## Out of the population", "",
             "The same fit on bodies the training poses and body model never showed it. *Anny's own body*: the "
             "first evaluation people's phenotypes made by Anny itself, without the real-people correction (which "
             "Anny's posing would not carry), in the rest pose and posed by Anny's own code (`jaxbody.evaluation."
             "poses`: " + ", ".join(POSES) + "), scanned whole and by one camera; the truth is the same body's "
             "measurements in the rest pose (a tailor's), the vertex error is against the posed body. These "
             "bodies lie outside the calibrated population the model learned (the real-people correction moves "
             "these people's lengths most at " + "; ".join(
                 f"{f['correction'][1]}, by {f['correction'][0]:.0f} mm on average ({sex})"
                 for sex, f in POSE_FACTS.items()) + "), so compare each pose with the same bodies' rest-pose row: "
             "the difference is what the pose costs. *Held-out body, (the rig)*: the held-out bodies of the main "
             "table (correction included, the truth their own measurements) posed through the shipped rig "
             "(`jaxbody.evaluation.poses.rig_posed`: the joints regressed from the body, Anny's 4 largest weights "
             "a vertex; on the posed Anny bodies above it lies within " + "; ".join(
                 f"{max(f['rig_p99']):.1f} mm ({sex})" for sex, f in POSE_FACTS.items() if f.get("rig_p99"))
             + " of Anny's own posing at the 99th percentile of vertices, the worst pose, a translation aside), "
             "whole scans: the fit poses with the same rig, so these rows are a best case for its pose freedom. "
             "On Anny's topology the fit turns each "
             "shoulder, elbow, hip and knee of Anny's skeleton (`jaxbody.inverse.skeleton`), not the wrists, "
             "spine or neck. *SPRING mean "
             "female*: the release's mean mesh (another body model, its own topology and arm pose, read from "
             "`../shared/spring`), truth its own control-point values; lengths compared: all but "
             + ", ".join(NOT_CARRIED) + " (not carried onto Anny, so their paths differ); vertex error: distance "
             "to the SPRING surface.", "",
             "| body | scan | fitted | length MAE (mm) | worst (mm) | weight (kg) | vertex mean (mm) | "
             "vertex p95 (mm) | within 2 std (%) | time per fit (s) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for (sex, what), per_kind in outside.items():
        keep = [j for j, m in enumerate(MEASUREMENT_NAMES) if j > 0 and (what != "SPRING mean female"
                                                                        or m not in NOT_CARRIED)]
        for kind, rs in per_kind.items():
            ok = [r for r in rs if r]
            if not ok:
                lines.append(f"| {sex}, {what} | {kind} | 0/{len(rs)} | - | - | - | - | - | - | - |")
                continue
            length = [np.abs(r["error"][keep]).mean() for r in ok]
            cover = 100 * np.mean([(np.abs(r["error"]) <= 2 * r["std"])[[0, *keep]] for r in ok])
            vm = np.mean([r["vertex"] for r in ok], axis=0)
            lines.append(f"| {sex}, {what} | {kind} | {len(ok)}/{len(rs)} | {np.mean(length):.2f} | "
                         f"{np.max(length):.2f} | {np.mean([abs(r['error'][0]) for r in ok]):.2f} | {vm[0]:.1f} | "
                         f"{vm[1]:.1f} | {cover:.0f} | {np.mean([r['seconds'] for r in ok]):.1f} |")
    return lines + [""]


def _report(results, kinds, args, outside):
    lines = ["# Inverse mode: measurements from partial scans", "",
             "**Bodies from outside the model first**: `docs/inverse_spring.md` holds the main table for real "
             "scans, the SPRING release's mean female and male (another body model) and smooth warps of them, "
             "scanned whole, back half removed, by one camera and by two, against the release's own control "
             "points. This report holds the model's own held-out bodies and Anny bodies in other poses; they are a "
             "best case.", "",
             f"Generated by `python benchmarks/inverse_fit.py --bodies {args.bodies} --calibration-bodies "
             f"{args.calibration_bodies}{' --calibrate' if args.calibrate else ''}` (one run, this 2-core CPU). "
             "Held-out bodies of the default models (Anny's closest bodies to real people, never trained on), "
             "scanned by `jaxbody.evaluation.scans` with 2 mm noise, a random turn about the vertical and a random "
             "shift of about 0.5 m, and fitted by `fit_scan`. Length-average MAE of the 18 lengths (mm), weight "
             "MAE (kg), the completed body's vertex error against the true body (mm; vertex-weighted, so the "
             "finely meshed face and hands count most), the share of recovered measurements within their "
             "reported 2 std of the truth (goal 90-98 %), and the time per fit (after the first, which compiles).",
             "", "Scan kinds: *whole*; *back half removed* (the points behind the median depth); *single view* "
             "(what one depth camera at a random height, 0.6-1.8 m, and azimuth sees, self-occlusion included: a "
             "z-buffer, one point per 4 mm pixel); *two views* (two such cameras facing each other); *arms "
             "removed*; *head and feet removed* (above the chin, below the ankles); *small share* (the 12.5 % "
             "of the surface beyond a vertical plane of random azimuth: one side of the person, as points); "
             "*small share, mesh* (the same cut of the body's own mesh, its faces kept, as a partial mesh file "
             "holds it: the fit samples its surface evenly).", ""]
    summary = []
    for sex, per_kind in results.items():
        kappa, floor, term = calibration(sex)
        lines += [f"## {sex}", "", f"Uncertainty calibration in use: kappa {kappa:g}; floor / unseen term (mm, kg) "
                  + ", ".join(f"{m} {f:.1f} / {u:.1f}" for m, f, u in zip(MEASUREMENT_NAMES, floor, term)) + "; "
                  + ("mismatch terms (`jaxbody/inverse/mismatch.npz`, for fits leaving a residual beyond the "
                     "reference: the other poses' rows) in use." if mismatch(sex).any() else
                     "no mismatch terms in use (`jaxbody/inverse/mismatch.npz` holds none for the sex yet)."), "",
                  "| scan | surface seen (%) | fitted | length MAE (mm) | worst body (mm) | weight MAE (kg) | "
                  "vertex mean (mm) | vertex p95 (mm) | within 2 std (%) | time per fit (s) |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for kind in kinds:
            rs = per_kind[kind]
            ok = [r for r in rs if r]
            if not ok:
                lines.append(f"| {kind} | - | 0/{len(rs)} | - | - | - | - | - | - | - |")
                summary.append((sex, kind, None, None, None, None, 0, len(rs)))
                continue
            length = [np.abs(r["error"][1:]).mean() for r in ok]
            cover = 100 * np.mean([np.abs(r["error"]) <= 2 * r["std"] for r in ok])
            vm = np.mean([r["vertex"] for r in ok], axis=0)
            sec = np.mean([r["seconds"] for r in ok])
            lines.append(f"| {kind} | {100 * np.mean([r['share'] for r in ok]):.0f} | {len(ok)}/{len(rs)} | "
                         f"{np.mean(length):.2f} | {np.max(length):.2f} | "
                         f"{np.mean([abs(r['error'][0]) for r in ok]):.2f} | {vm[0]:.1f} | {vm[1]:.1f} | "
                         f"{cover:.0f} | {sec:.1f} |")
            summary.append((sex, kind, np.mean(length), vm[1], cover, sec, len(ok), len(rs)))
        lines += ["", "MAE per measurement (mm; weight kg):", "",
                  "| measurement | " + " | ".join(kinds) + " |", "|---|" + "---|" * len(kinds)]
        for j, m in enumerate(MEASUREMENT_NAMES):
            cells = [f"{np.mean([abs(r['error'][j]) for r in per_kind[k] if r]):.1f}"
                     if any(per_kind[k]) else "-" for k in kinds]
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += _outside_rows(outside)
    lines += ["## Refused scans", "", "Every scan not fitted, with the first refusal's words (a refusal is a "
              "`ScanError` or `ConvergenceError` saying why; none of these is a crash):", ""]
    for (label, kind), messages in REFUSALS.items():
        if "calibration" not in label and "warm-up" not in label:
            lines.append(f"- {label}, {kind}: {len(messages)} refused: \"{messages[0]}\"")
    lines += ["", "## Goals (the scan kinds above)", ""]
    lines += _goals(summary)
    lines += ["", "Other poses (goal: whole scans at most 3 mm, none refused; Anny's own bodies in the rest pose "
              "are listed under the same goal as the posed rows' reference):", ""] + _pose_goals(outside)
    small = [r for r in summary if r[1].startswith("small share")]
    answered = [r for r in small if r[2] is not None]
    strips = (f" Of the {sum(r[7] for r in small)} small-share scans above, {sum(r[7] - r[6] for r in small)} "
              f"were refused (by these rules or another: the first refusal of each kind is quoted above); "
              f"{sum(r[6] for r in answered)} passed every rule and were answered"
              + (f" (length MAE up to {max(r[2] for r in answered):.0f} mm, vertex p95 up to "
                 f"{max(r[3] for r in answered):.0f} mm): the two rules do not catch every strip." if answered else
                 ".") if small else "")
    lines += ["", "What limits the missed rows: a *small share* of one side (12.5 % of the surface) does not place a "
              "body: the fit's distinct placements (turned by more than a quarter turn from each other) fit such a "
              "strip nearly equally well, so the fit refuses a scan whose best fit turned by over a quarter turn "
              f"from the best costs under {MIN_PLACEMENT_MARGIN:.2f} times the best's (`jaxbody.inverse.is_body."
              "check_placed`), and, after the full fit, one that leaves the body's lengths over "
              f"{MAX_SPREAD_LEFT:.3f} of people's spread (the body posterior's std over the population's, the "
              "median over the 18 lengths: `is_body.check_spread`; a strip placed the wrong way round fits its "
              "points worse and shows little, so it leaves more); both thresholds chosen on other scans "
              "(`docs/scan_thresholds.md`), the rules the same for every kind of scan."
              f"{strips} *Other poses* (whole scans, length MAE): " + _pose_summary(outside, results,
                                                                                       args.pose_bodies)
              + " *Uncertainty*: the calibration is one floor and one unseen "
              "term per measurement, shared by every scan kind; a kind whose errors are smaller or larger than the "
              "pooled ones lands above or below 95 %."]
    lines += ["", "How the fit works: `jaxbody/inverse/fit.py`'s docstring. The scan is thinned evenly (a voxel "
              "grid), stood up both ways, placed by a batched rigid search of the mean body (`jaxbody.inverse."
              "placement`: 12 turns, 5 horizontal offsets), the three best distinct placements fitted briefly with "
              "shape and the best kept, then an ICP loop of Optimistix Levenberg-Marquardt solves over pose, the 19 "
              "features, the population's residual modes and the turns of Anny's shoulders, elbows, hips and "
              "knees (linear blend skinning, `jaxbody.inverse.skeleton`; a stiff prior holds a bone whose part "
              "the scan has no points of), and the body is conformed to the scan along its "
              "normals, and measured (`fit_scan(..., on_scan=True)` takes each measurement on the scan where it "
              "shows the path instead, `jaxbody.inverse.on_scan`: off by default and in these rows). The "
              "uncertainty is a Laplace posterior "
              "over the body (unseen parts keep the population's spread; it counts for the share of each path the "
              "scan does not show) plus per-measurement floors; kappa and floors are fitted on other "
              "held-out bodies than these (`--calibrate`).", "",
              "These bodies are held out but drawn from the model's own population, whose shape space the "
              "residual modes span almost entirely; a real scan lies partly outside it (docs/inverse_spring.md "
              "fits the SPRING means and warps of them, another body model). The figures are a best case for real "
              "scans."]
    (ROOT / "docs" / "inverse.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def _whole_mae(rs):
    ok = [r for r in rs if r]
    return float(np.mean([np.abs(r["error"][1:]).mean() for r in ok])) if ok else float("nan")


def _pose_summary(outside, results, pose_bodies):
    """What the pose costs, in words from the rows: each posed row against its unposed reference."""
    parts = []
    for sex in results:
        rows = {w: k["whole"] for (s_, w), k in outside.items() if s_ == sex and "whole" in k}
        rest = _whole_mae(rows.pop("Anny's own body, rest pose", []))
        anny = [_whole_mae(r) for w, r in rows.items() if w.startswith("Anny")]
        rig = [_whole_mae(r) for w, r in rows.items() if w.endswith("(the rig)")]
        standing = _whole_mae(results[sex].get("whole", [])[:pose_bodies])
        if anny and rig and np.isfinite([rest, standing]).all():
            parts.append(f"{sex}: Anny's own bodies {rest:.1f} mm in the rest pose, {np.nanmin(anny):.1f}-"
                         f"{np.nanmax(anny):.1f} posed (posed minus rest {np.nanmin(anny) - rest:+.1f} to "
                         f"{np.nanmax(anny) - rest:+.1f}); the same held-out bodies {standing:.1f} standing (the "
                         f"first {pose_bodies} of the main table), {np.nanmin(rig):.1f}-{np.nanmax(rig):.1f} posed "
                         f"through the rig ({np.nanmin(rig) - standing:+.1f} to {np.nanmax(rig) - standing:+.1f})")
    return ("; ".join(parts) + ". The difference from each reference is what the pose costs; what the reference "
            "itself reads is the body: Anny's own bodies are not the calibrated ones the model learned.") \
        if parts else "no rows to compare (whole scans not run)."


def _pose_goals(outside):
    out = []
    for (sex, what), per_kind in outside.items():
        rs = per_kind.get("whole")
        if rs is None or "SPRING" in what:
            continue
        ok = [r for r in rs if r]
        if not ok:
            out.append(f"- {sex}, {what}, whole: **no body fitted** (0/{len(rs)}): goal missed.")
            continue
        mae = float(np.mean([np.abs(r["error"][1:]).mean() for r in ok]))
        misses = ([f"length MAE {mae:.2f} mm over 3 by {mae - 3:.2f}"] if mae > 3 else []) + (
            [f"{len(rs) - len(ok)} of {len(rs)} refused"] if len(ok) < len(rs) else [])
        out.append(f"- {sex}, {what}, whole: " + ("met" if not misses else "**missed**: " + "; ".join(misses))
                   + f" (length MAE {mae:.2f} mm).")
    return out


def _goals(summary):
    out = []
    for sex, kind, mae, p95, cover, sec, ok, n in summary:
        goal = 2.0 if kind == "whole" else 8.0
        if mae is None:
            out.append(f"- {sex}, {kind}: **no body fitted** (0/{n}): goal missed.")
            continue
        misses = []
        if mae > goal:
            misses.append(f"length MAE {mae:.2f} mm over the {goal:g} mm goal by {mae - goal:.2f}")
        if p95 > 30:
            misses.append(f"vertex p95 {p95:.1f} mm over 30")
        if not 90 <= cover <= 98:
            misses.append(f"{cover:.0f} % within 2 std, outside 90-98")
        if sec > 5:
            misses.append(f"{sec:.1f} s a fit, over 5")
        if ok < n:
            misses.append(f"{n - ok} of {n} scans refused or not fitted")
        out.append(f"- {sex}, {kind}: " + ("all goals met" if not misses else "**missed**: " + "; ".join(misses))
                   + f" (length MAE {mae:.2f} mm, p95 {p95:.1f} mm, {cover:.0f} % within 2 std, {sec:.1f} s).")
    return out


if __name__ == "__main__":
    main()
