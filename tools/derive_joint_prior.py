"""How stiffly the inverse fit should hold the elbows and knees where the scan shows them: a study on validation
scans, written to docs/joint_prior.md.

The fit turns each shoulder, elbow, hip and knee (``jaxbody.inverse.skeleton``)
under a prior of POSE_PRIOR per radian where the scan shows the bone's part.
On standing scans of another body model (the SPRING means, warped) the
fitted knees bend 8-27 degrees: the fit explains the other model's leg shape
by a pose, and measuring the body turned back to the training pose reads the
legs long. A stiffer prior on the elbows and knees alone
(``jaxbody.inverse.residual.JOINT_PRIOR``) trades that against scans that do
bend them. Each value of GRID is fitted on:

- out of the model: warps of both SPRING means drawn with WARP_SEED (no report
  uses it; ``docs/inverse_spring.md`` reports seed 0 and calibrates on 100),
  whole (200 000 points) and single view; truth the release's control points;
  length MAE over the lengths the release's paths carry;
- in it: held-out test bodies POSED_BODIES of each sex (after every body a
  report fits) posed through the rig with the elbows bent 30 degrees and the
  knees bent 15 (``jaxbody.evaluation.poses.rig_posed``), whole scans.

Chosen: the value with the lowest warp MAE among those that keep the posed
bodies within POSED_GOAL (issue 28's goal for posed whole scans). The fits are
not judged (``judge=False``): the study measures accuracy, not the is-body
rules. The doc names the chosen value beside the one the fit uses
(``jaxbody.inverse.residual.JOINT_PRIOR``), which is set by hand: a choice
becomes the fit's only with the inverse reports rerun on it.

    python tools/derive_joint_prior.py   # needs ../shared/spring and the default models; about 7 min
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from jaxbody.data.mesh_io import read_obj
from jaxbody.errors import ScanError
from jaxbody.evaluation.experiments import test_split
from jaxbody.evaluation.poses import rig_posed
from jaxbody.evaluation.scans import scan_body
from jaxbody.evaluation.warps import WARPS, warp
from jaxbody.inverse import residual
from jaxbody.inverse.fit import fit_scan
from jaxbody.measurements import MEASUREMENT_NAMES, load_definition, measure
from jaxbody.measurements.measure import measure_batch
from jaxbody.model.file import load_model
from jaxbody.training.pipeline import config_dataset, load_config

ROOT = Path(__file__).resolve().parents[1]
SPRING = ROOT.parent / "shared" / "spring"
GRID = (0.02, 0.1, 0.2, 0.5)
WARP_SEED = 300
POSED_BODIES = slice(20, 23)
POSES = ("elbows bent 30 deg", "knees bent 15 deg")
POSED_GOAL = 3.0  # mm
# The lengths the release's paths carry onto Anny (docs/definition_transfer.md; inverse_spring compares these).
CARRIED = [i for i, k in enumerate(MEASUREMENT_NAMES)
           if k not in ("weight", "wrist", "neck_shoulder_elbow_wrist", "shoulder_to_midhand")]


def scans() -> list[tuple[str, str, object, np.ndarray, np.ndarray, np.ndarray | None]]:
    """(set, sex, model, scan points, truth, faces or None) for every validation scan, made once."""
    out = []
    for sex in ("female", "male"):
        model = load_model(sex=sex)
        v, f = read_obj(SPRING / f"{sex}_mean.obj")
        v, f = np.asarray(v, np.float64), np.asarray(f)
        definition = load_definition(SPRING / "body_control_points.txt", mesh=(v, f))
        rng = np.random.default_rng(WARP_SEED)
        for name in WARPS:
            body = warp(v, name, rng)
            truth = np.asarray(measure(definition, body.astype(np.float32)))
            for kind in ("whole", "single view"):
                scan = scan_body(body, f, kind, rng, arm_shares=np.zeros((2, len(body))),
                                 n=200_000 if kind == "whole" else 30_000)
                out.append(("warps", sex, model, scan["points"], truth, None))
        test = test_split(model, config_dataset(load_config("default"), sex, progress=False)[0])
        bodies = test.vertices[POSED_BODIES].astype(np.float64)
        truth = np.asarray(measure_batch(model.definition, test.vertices[POSED_BODIES]))
        for pose in POSES:
            for b, t in zip(rig_posed(bodies, pose), truth):
                scan = scan_body(b, np.asarray(model.faces), "whole", rng, arm_shares=np.asarray(model.arm_shares))
                out.append(("posed", sex, model, scan["points"], t, scan["faces"]))
    return out


def errors(validation, prior: float) -> dict:
    """{set: [length MAE of each scan, mm]} fitted with the elbows' and knees' seen prior at ``prior``."""
    held, residual.JOINT_PRIOR = residual.JOINT_PRIOR, prior
    try:
        out = {"warps": [], "posed": [], "refused": 0}
        for which, _, model, points, truth, faces in validation:
            try:
                fit = fit_scan(model, points, faces=faces, judge=False, throw=False)  # a fit that did not settle
                # is still its answer here
            except ScanError:  # the fitted body does not fit the points at all
                out["refused"] += 1
                continue
            est = np.array([fit.measurements[k] for k in MEASUREMENT_NAMES])
            keep = CARRIED if which == "warps" else slice(1, None)
            out[which].append(float(np.abs(est - truth)[keep].mean()))
        return out
    finally:
        residual.JOINT_PRIOR = held


def choose(table: dict) -> float | None:
    """The grid value with the lowest warp MAE of those whose posed bodies stay within POSED_GOAL (None: none do)."""
    ok = [p for p, r in table.items() if np.mean(r["posed"]) <= POSED_GOAL]
    return min(ok, key=lambda p: np.mean(table[p]["warps"])) if ok else None


def main():
    if not (SPRING / "male_mean.obj").exists():
        raise SystemExit(f"no SPRING means at {SPRING}: the study needs them")
    t0 = time.perf_counter()
    validation = scans()
    table = {}
    for p in GRID:
        table[p] = errors(validation, p)
        print(f"  prior {p:g}: warps {np.mean(table[p]['warps']):.2f} mm, posed {np.mean(table[p]['posed']):.2f} mm, "
              f"{table[p]['refused']} refused", flush=True)
    chosen = choose(table)
    n_w, n_p = (sum(v[0] == s for v in validation) for s in ("warps", "posed"))
    lines = ["# The elbows' and knees' pose prior", "",
             f"Written by `python tools/derive_joint_prior.py` ({(time.perf_counter() - t0) / 60:.0f} min on this "
             "2-core CPU); the method is its docstring. Validation scans only: "
             f"{n_w} of the SPRING means' warps (seed {WARP_SEED}, {', '.join(WARPS)}; whole and single view) and "
             f"{n_p} held-out bodies posed through the rig ({', '.join(POSES)}; whole), neither in any report.", "",
             "| elbow and knee prior (per radian) | SPRING warps, length MAE (mm) | posed bodies, length MAE (mm) | "
             "not fitted |", "|---|---|---|---|"]
    for p, r in table.items():
        lines.append(f"| {p:g} | {np.mean(r['warps']):.2f} | {np.mean(r['posed']):.2f} | {r['refused']} |")
    lines += ["", f"Chosen (lowest warp MAE with the posed bodies within {POSED_GOAL:g} mm): "
              + (f"**{chosen:g}**" if chosen is not None else "**none** of the grid keeps the posed bodies in")
              + f". In use (`jaxbody.inverse.residual.JOINT_PRIOR`, set by hand): **{residual.JOINT_PRIOR:g}**"
              + ("." if chosen == residual.JOINT_PRIOR else " (not the choice: the inverse reports are of the value "
                 "in use).") + " The fits are unjudged (`judge=False`); the SPRING warps are of the same two means "
              "that `docs/inverse_spring.md` reports other warps of."]
    (ROOT / "docs" / "joint_prior.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
