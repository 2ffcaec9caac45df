"""Inverse mode on bodies from outside the model: the SPRING means and smooth warps of them, both sexes.

The default models are trained on Anny bodies in Anny's A-pose; the SPRING
release's mean female and male (read from ../shared/spring, never copied) are
another body model's meshes, of another topology, in their own pose. Each is
warped smoothly as people differ (WARPS: taller and slimmer, a fuller belly, a
fuller seat, fuller all round), scanned as jaxbody.evaluation.scans scans (whole
at 200000 points, back half removed, one depth camera, two facing cameras; 2 mm
noise, a random turn and shift) and fitted by `fit_scan`. The truth is the
release's own control points measured on the warped mesh.

Three figures per row: the error of the fitted body's measurements (what
`fit_scan` answers by default), of the measurements taken on the scan
(`on_scan=True`, jaxbody.inverse.on_scan; both come from one fit), and of the change: the recovered values of a warped
body less those of its unwarped mean, against the truth's change (what is left
once a constant offset between the release's paths on SPRING and the carried
paths on Anny cancels). The wrist and the two sleeve lengths are Anny's own
paths, not the release's carried (docs/definition_transfer.md): they are
shown but left out of the averages. Warp amplitudes are drawn with --seed.

--calibrate first fits the uncertainty's mismatch terms (jaxbody.inverse.uncertainty: error per mm of the
fit's residual beyond what the model's own bodies leave) on other warps of the two means (drawn with
--calibration-seed; the unwarped means, which the report holds, are not used) and writes
jaxbody/inverse/mismatch.npz; the report then uses them. Nothing else is chosen on these bodies.

    python benchmarks/inverse_spring.py [--spring-dir ../shared/spring] [--seed 0] [--calibrate]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from jaxbody.data.mesh_io import read_obj
from jaxbody.errors import ConvergenceError, ScanError
from jaxbody.evaluation.scans import scan_body
from jaxbody.evaluation.warps import WARPS, warp
from jaxbody.inverse.fit import fit_scan
from jaxbody.inverse.uncertainty import MISMATCH_FILE, RESIDUAL_REFERENCE, calibration, measurement_std, mismatch
from jaxbody.measurements import MEASUREMENT_NAMES, load_definition, measure
from jaxbody.model.file import load_model

ROOT = Path(__file__).resolve().parents[1]
KINDS = ("whole", "back half removed", "single view", "two views")
NOT_CARRIED = ("wrist", "neck_shoulder_elbow_wrist", "shoulder_to_midhand")
LARGE_GIRTHS = ("chest", "belly_button_waist", "gluteal_hip", "natural_waist", "maximum_hip")
USED = [i for i, k in enumerate(MEASUREMENT_NAMES) if k not in NOT_CARRIED and k != "weight"]
TARGET = 0.95  # share within 2 std the mismatch terms aim at


def fit_one(model, body, faces, kind, rng):
    scan = scan_body(body, faces, kind, rng, arm_shares=np.zeros((2, len(body))),
                     n=200_000 if kind in ("whole", "back half removed") else 30_000)
    t0 = time.perf_counter()
    try:
        fit = fit_scan(model, scan["points"], on_scan=True)  # both: taken on the scan, and the body's own
    except (ScanError, ConvergenceError) as e:
        return {"refused": str(e)}
    seconds = time.perf_counter() - t0
    values = {k: np.array([getattr(fit, k)[n] for n in MEASUREMENT_NAMES])
              for k in ("measurements", "model_measurements", "shown")}
    # What fit_scan answers by default (on_scan=False): the body's own values, its posterior over every path.
    terms = (*fit.posterior_terms[:4], np.zeros(19), fit.posterior_terms[5])
    return {"seconds": seconds, "terms": terms, "on_scan": values["measurements"], "shown": values["shown"],
            "body": values["model_measurements"],
            "uncertainty": measurement_std(terms, *calibration(model.sex), mismatch(model.sex))}


def calibrate(spring, seed):
    """{sex: (19,) mismatch terms}: per measurement, the smallest term that holds TARGET of the errors within
    2 std (the std with it) over the fits of warps drawn with seed; written to MISMATCH_FILE."""
    import io

    from jaxbody.data.atomic import atomic_write_bytes

    rng, arrays = np.random.default_rng(seed), {}
    grid = np.concatenate([[0.0], np.geomspace(0.01, 200.0, 400)])
    for sex in ("female", "male"):
        v, f = read_obj(spring / f"{sex}_mean.obj")
        v, f = np.asarray(v, np.float64), np.asarray(f)
        definition = load_definition(spring / "body_control_points.txt", mesh=(v, f))
        model = load_model(sex=sex)
        err, base, excess = [], [], []
        for w in WARPS:
            body = warp(v, w, rng)
            truth = np.asarray(measure(definition, body.astype(np.float32)))
            for kind in KINDS:
                r = fit_one(model, body, f, kind, rng)
                if "refused" in r:
                    continue
                err.append(np.abs(r["body"] - truth))
                base.append(measurement_std(r["terms"], *calibration(sex)))  # without the mismatch term
                excess.append(r["terms"][5])
        err, base, excess = np.array(err), np.array(base), np.array(excess)
        if (excess > 0).sum() < 4:
            raise SystemExit(f"{sex}: {(excess > 0).sum()} of {len(excess)} calibration fits leave a residual beyond "
                             f"{RESIDUAL_REFERENCE} mm: too few to fit a mismatch term")
        arrays[f"mismatch_{sex}"] = np.array([
            next((g for g in grid if np.mean(err[:, m] <= 2 * np.sqrt(base[:, m] ** 2 + (g * excess) ** 2))
                  >= TARGET), grid[-1]) for m in range(19)])
        print(f"  {sex}: {len(excess)} calibration fits, excess residual {excess.mean():.1f} mm; mismatch "
              f"{np.round(arrays[f'mismatch_{sex}'], 1).tolist()}")
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    atomic_write_bytes(MISMATCH_FILE, buffer.getvalue())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--spring-dir", default=str(ROOT.parent / "shared" / "spring"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--calibrate", action="store_true")
    ap.add_argument("--calibration-seed", type=int, default=100)
    args = ap.parse_args()
    spring = Path(args.spring_dir)
    if not (spring / "male_mean.obj").exists():
        raise SystemExit(f"no SPRING means at {spring}: pass --spring-dir")
    if args.calibrate:
        if args.calibration_seed == args.seed:
            raise SystemExit("--calibration-seed must differ from --seed: the terms are fitted on other warps")
        calibrate(spring, args.calibration_seed)
    terms = {sex: mismatch(sex) for sex in ("female", "male")}
    calibrated = all(t.any() for t in terms.values())
    rng = np.random.default_rng(args.seed)
    lines = ["# Inverse mode on bodies from outside the model", "",
             f"Generated by `python benchmarks/inverse_spring.py --seed {args.seed}"
             f"{f' --calibrate --calibration-seed {args.calibration_seed}' if args.calibrate else ''}` (one run, "
             "this 2-core CPU): "
             "the SPRING release's mean female and male (another body model's topology and pose, read from "
             "`../shared/spring`) and smooth warps of each (" + ", ".join(WARPS) + "), scanned (whole: 200000 "
             "points; back half removed; one depth camera; two facing cameras; 2 mm noise, a random turn and "
             "shift) and fitted by `fit_scan` with the default model of the sex. Truth: the release's control "
             "points on the warped mesh. *body*: the fitted body's measurements, what `fit_scan` answers by default "
             "(the uncertainty and the goals are of these); *on scan*: each measurement taken on the scan where it "
             "shows the path (`on_scan=True`, the same fit); *change*: a warped "
             "body's values less its unwarped mean's, against the truth's change, which cancels what the carried "
             "definitions and the release's paths differ by on the two body models. Length-average MAE (mm) over "
             f"the {len(USED)} lengths the release's paths carry (the wrist and the sleeves, Anny's own paths, "
             "left out); largest large-girth error (chest, waists, hips); share of all 19 within 2 std of the "
             "uncertainty (" + ("with the mismatch terms of `jaxbody/inverse/mismatch.npz`, fitted on other warps "
             "of the same two means: `--calibrate`" if calibrated else "no mismatch terms: "
             "`jaxbody/inverse/mismatch.npz` holds none") + "); the paths' share shown by the scan; the time of a "
             "fit (after a first, which compiles) with `on_scan=True`, which adds the scan's own readings to "
             "the default fit. Goals (issue 28): at most 5 mm whole, 8 mm single "
             "view; every large girth within 9 mm whole; 90-98 % within 2 std. This is a best case in one way "
             "(the warps are of our own making) and a hard one in another (the truth is another body model's "
             "paths).", ""]
    summary, refused = [], 0
    for sex in ("female", "male"):
        v, f = read_obj(spring / f"{sex}_mean.obj")
        v, f = np.asarray(v, np.float64), np.asarray(f)
        definition = load_definition(spring / "body_control_points.txt", mesh=(v, f))
        model = load_model(sex=sex)
        fit_one(model, v, f, "single view", np.random.default_rng(999))  # compiles: the rows time warm fits
        bodies = {"mean": v, **{w: warp(v, w, rng) for w in WARPS}}
        truth = {b: np.asarray(measure(definition, x.astype(np.float32))) for b, x in bodies.items()}
        rows = {(b, k): fit_one(model, x, f, k, rng) for b, x in bodies.items() for k in KINDS}
        lines += [f"## {sex}", "", "| body | scan | fitted | body | on scan | change, body | change, on scan | "
                  "largest large girth, body | within 2 std (%) | shown (%) | s |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for (b, k), r in rows.items():
            if "refused" in r:
                lines.append(f"| {b} | {k} | refused: {r['refused'][:90]} | | | | | | | | |")
                refused += 1
                continue
            err = r["body"] - truth[b]  # what fit_scan answers by default
            base = rows[("mean", k)]
            changes = ["-", "-"] if b == "mean" or "refused" in base else [
                f"{np.abs(r[key] - truth[b] - (base[key] - truth['mean']))[USED].mean():.1f}"
                for key in ("body", "on_scan")]
            girth = max(abs(err[MEASUREMENT_NAMES.index(g)]) for g in LARGE_GIRTHS)
            within = 100 * np.mean(np.abs(err) <= 2 * r["uncertainty"])
            lines.append(f"| {b} | {k} | yes | {np.abs(err)[USED].mean():.1f} | "
                         f"{np.abs(r['on_scan'] - truth[b])[USED].mean():.1f} | {' | '.join(changes)} | "
                         f"{girth:.0f} | "
                         f"{within:.0f} | {100 * r['shown'][USED].mean():.0f} | {r['seconds']:.1f} |")
            other = measurement_std(r["terms"], *calibration(sex), terms["male" if sex == "female" else "female"])
            summary.append((sex, b, k, err, r, other))
        lines += ["", "Per measurement, whole scans (the body's error, mm; weight kg):", "",
                  "| measurement | " + " | ".join(bodies) + " |", "|---|" + "---|" * len(bodies)]
        for i, name in enumerate(MEASUREMENT_NAMES):
            cells = [("refused" if "refused" in rows[(b, "whole")] else
                      f"{rows[(b, 'whole')]['body'][i] - truth[b][i]:+.1f}") for b in bodies]
            lines.append(f"| {name}{' (Anny path)' if name in NOT_CARRIED else ''} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += _verdict(summary, refused, calibrated)
    (ROOT / "docs" / "inverse_spring.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def _verdict(summary, refused, calibrated):
    """The goals against what was measured, said from the numbers."""
    out = ["## Against the goals", ""]
    for kind, goal in (("whole", 5.0), ("single view", 8.0)):
        fitted = [(e, r) for _, _, k, e, r, _ in summary if k == kind]
        if not fitted:
            out.append(f"- {kind}: every scan refused.")
            continue
        body_mae = np.mean([np.abs(e)[USED].mean() for e, _ in fitted])
        scan_mae = np.mean([np.abs(r["on_scan"] - (r["body"] - e))[USED].mean() for e, r in fitted])
        out.append(f"- {kind}: length-average MAE {body_mae:.1f} mm, the fitted body's (what `fit_scan` answers; "
                   f"goal {goal:g} mm: {'met' if body_mae <= goal else 'missed'}); {scan_mae:.1f} mm taken on the "
                   f"scan (`on_scan=True`); over {len(fitted)} fitted scans of both sexes.")
        if kind == "whole":
            girths = [MEASUREMENT_NAMES.index(g) for g in LARGE_GIRTHS]
            worst = max(np.abs(e[girths]).max() for e, _ in fitted)
            out.append(f"- Large girths on a whole scan: the largest error {worst:.0f} mm (goal: every one within "
                       f"9 mm: {'met' if worst <= 9 else 'missed'}).")
    out.append(f"- Refused (not a body, or not fitted): {refused} of {refused + len(summary)} scans (goal: none).")
    for label, pick in (("all 19", slice(None)), (f"the {len(USED)} carried lengths", USED)):
        within = 100 * np.mean([np.mean((np.abs(e) <= 2 * r["uncertainty"])[pick]) for *_, e, r, _ in summary])
        cross = 100 * np.mean([np.mean((np.abs(e) <= 2 * o)[pick]) for *_, e, _, o in summary])
        out.append(f"- Within 2 std, {label}: {within:.0f} % over every fitted scan (goal 90-98 %: "
                   f"{'met' if 90 <= within <= 98 else 'missed'}); with each sex's mismatch terms taken from the "
                   f"other sex's warps instead, {cross:.0f} %. "
                   + ("The shipped terms are fitted on other warps of the same two means, whose offsets these "
                      "bodies share, so the first figure is a best case; the second is a fairer guess for people "
                      "the warps do not resemble." if calibrated else "No mismatch terms were in use."))
    return out + [""]


if __name__ == "__main__":
    main()
