"""Selector study: which per-facet selection earns its place (writes docs/selector.md).

On the default model's own population, every variant below is fitted on its training bodies less a seeded
validation split (VALIDATION_FRACTION of them), chosen by its figures on that validation split, and reported on
the model's seeded held-out bodies as well (the bodies behind `docs/results.md`, which take no part in the
choice). Every variant is fitted as a per-facet affine map Q(x) = Q0 + x W on the 19 standardized features, collapsed to
a vertex basis like the shipped methods, and measured the same way:

- ``rfe det Q, k=9``: the paper's Selector (RFE on a linear regression of det Q), 9 measurements per facet;
- ``rfe 9 entries, k=9``: RFE on the regression of all 9 entries of Q (the direction of the stretch, not only
  the change of area);
- ``no selection``: all 19 measurements on every facet;
- ``rfe det Q, k by CV``: the det-Q ranking, with k chosen per facet by 5-fold cross-validation of the
  Q-entry prediction error;
- ours, ``all 19, ridge by CV``: no selection, a ridge penalty (one value for all facets, chosen by 5-fold
  cross-validation) against over-fitting;
- ours, ``rfe det Q + part bindings``: the det-Q masks united with the SPRING part bindings of the facet, a
  locality prior from the body's parts added to the data's choice;
- the two baselines as the release builds them, ``spring`` and ``global``.

Reported per variant: the paper's Table 2 on the validation and on the held-out bodies (all 19 given; length
average, weight, per measurement, vertex error), and locality on ten edits from the mean body with the other 18
inputs held (the paper's protocol): the share of the edit the mesh reaches, the change leaking into the other 17
lengths, and the share of the displacement that falls outside the edited measurement's region (the vertices within
REGION_M of its path on the mean body). Also how many of the facets along each path keep that measurement
(the paper's masks keep each measurement on 90-100 % of them), and pictures of the masks on the body.

    python benchmarks/selector_study.py [--sexes female male]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax
import numpy as np

from jaxbody.data.mesh_graph import place_on_floor
from jaxbody.data.synth import anny_model
from jaxbody.deformation.gradients import deformation_gradients_batch
from jaxbody.deformation.vertex_solve import make_solver
from jaxbody.evaluation.experiments import LENGTHS, vertex_errors
from jaxbody.evaluation.figures import png
from jaxbody.evaluation.render import contact_sheet, render
from jaxbody.measurements.measure import measure_batch, path_points
from jaxbody.measurements.names import MEASUREMENT_NAMES
from jaxbody.model.file import load_model
from jaxbody.model.maps import DEFAULT_METHOD, METHOD_LABELS, MethodMaps
from jaxbody.online.maps import features_of
from jaxbody.training.body_parts import anny_vertex_parts, binding_table
from jaxbody.training.collapse import collapse
from jaxbody.training.facet_maps import fit_facet_maps
from jaxbody.training.global_map import fit_global
from jaxbody.training.pipeline import config_dataset, load_config, split
from jaxbody.training.selector import masked_least_squares, rfe_ranking

ROOT = Path(__file__).resolve().parents[1]
EDITS = {"chest": 100.0, "natural_waist": 80.0, "gluteal_hip": 120.0, "maximum_hip": 100.0, "neck": 25.0,
         "upper_arm": 30.0, "maximum_thigh": 50.0, "knee": 25.0, "crotch_knee_floor": 40.0,
         "shoulder_to_midhand": 30.0}  # mm from the mean body: torso girths, limb girths, lengths
REGION_M = 0.10  # a measurement's region: the vertices within this distance of its path on the mean body
PATH_M = 0.02  # the facets "along" a path: centroid within this distance of its points
K_CHOICES = (3, 5, 7, 9, 11, 13, 15, 17, 19)
RIDGES = (0.0, 0.003, 0.01, 0.03, 0.1, 0.3)
FOLDS = 5
PICTURED = ("chest", "gluteal_hip", "neck", "knee")
# The study's variants that jaxbody ships as methods.
SHIPPED = {"no selection": "local_all", "rfe det Q, k=9 (paper)": "rfe", "spring (release)": "spring",
           "global (release)": "global"}
VALIDATION_FRACTION = 0.15  # of the model's training bodies: what the choice is made on
FALLBACK_REACH = 0.90  # without a variant meeting every goal: the most accurate that reaches this much of every edit
N_IDX = MEASUREMENT_NAMES.index

_fit_all = jax.jit(jax.vmap(masked_least_squares, in_axes=(None, 0, 0, None)))


def cv_errors(x, q, settings, seed=0):
    """(len(settings), F) held-out squared error of the Q entries, summed over FOLDS folds.

    settings: [(masks (F, D) bool, ridge)], each fitted per fold as fit_facet_maps fits (ridge on X^T X / N).
    """
    n, f = q.shape[:2]
    folds = np.array_split(np.random.default_rng(seed).permutation(n), FOLDS)
    err = np.zeros((len(settings), f))
    for val in folds:
        tr = np.setdiff1d(np.arange(n), val)
        xt, qt = x[tr], q[tr].reshape(len(tr), f, 9)
        mx = xt.mean(0)
        xc = (xt - mx).astype(np.float32)
        cross = np.einsum("nd,nfk->fdk", xc, qt, optimize=True) / len(tr)  # X^T (Q - mean Q): X is centred
        gram = (xc.T @ xc / len(tr)).astype(np.float32)
        qm = qt.mean(0)
        xv = (x[val] - mx).astype(np.float32)
        qv = q[val].reshape(len(val), f, 9)
        for s, (masks, ridge) in enumerate(settings):
            w = np.asarray(_fit_all(gram, cross, masks, np.float32(ridge)))
            resid = qv - qm - np.einsum("nd,fdk->nfk", xv, w, optimize=True)
            err[s] += np.einsum("nfk,nfk->f", resid, resid)
    return err


def bodies(maps: MethodMaps, x: np.ndarray) -> np.ndarray:
    """(B, V, 3) bodies of standardized features through a collapsed basis, feet on the floor."""
    v = np.asarray(x, np.float32) @ np.asarray(maps.linear) + np.asarray(maps.offset)
    return place_on_floor(v.reshape(len(x), -1, 3))


def study(sex: str, log=print) -> dict:
    t0 = time.perf_counter()
    model = load_model(sex=sex)
    cfg = load_config("default")
    ds = config_dataset(cfg, sex, progress=False)[0]
    if ds.content_hash != model.dataset_hash:
        raise SystemExit(f"the {sex} population is not the model's: retrain the default model")
    tcfg = cfg["train"]
    tr, te = split(len(ds), float(tcfg["test_fraction"]), int(tcfg["split_seed"]))
    fit_part, val_part = split(len(tr), VALIDATION_FRACTION, int(tcfg["split_seed"]) + 1)
    tr, va = tr[fit_part], tr[val_part]
    definition, faces = model.definition, np.asarray(model.faces)
    train_v, val_v, test_v = ds.vertices[tr], ds.vertices[va], ds.vertices[te]
    meas_tr, meas_va, meas_te = (measure_batch(definition, v) for v in (train_v, val_v, test_v))
    x = np.asarray(features_of(model, meas_tr), np.float64)
    template = np.asarray(model.template)
    q = deformation_gradients_batch(train_v, template, faces)
    log(f"[{sex}] {len(tr)} fitting, {len(va)} validation, {len(te)} held-out bodies; deformations "
        f"({time.perf_counter() - t0:.0f} s)")

    rank_det = rfe_ranking(x, np.linalg.det(q), k=1)
    rank_q = rfe_ranking(x, q.reshape(len(q), q.shape[1], 9), k=1)
    m = anny_model()
    parts = anny_vertex_parts(list(m.bone_labels), m.vertex_bone_indices.numpy(), m.vertex_bone_weights.numpy())
    binding = binding_table()[parts[faces]].any(axis=1)  # the release's union rule
    log(f"[{sex}] rankings ({time.perf_counter() - t0:.0f} s)")

    k_err = cv_errors(x, q, [(rank_det <= k, 0.0) for k in K_CHOICES])
    best_k = np.asarray(K_CHOICES)[k_err.argmin(0)]
    ones = np.ones_like(rank_det, bool)
    r_err = cv_errors(x, q, [(ones, r) for r in RIDGES])
    ridge = RIDGES[int(r_err.sum(1).argmin())]
    log(f"[{sex}] cross-validation: median k {np.median(best_k):.0f}, ridge {ridge} ({time.perf_counter() - t0:.0f} s)")

    variants = {
        "rfe det Q, k=9 (paper)": (rank_det <= 9, 0.0),
        "rfe 9 entries, k=9": (rank_q <= 9, 0.0),
        "no selection": (ones, 0.0),
        "rfe det Q, k by CV": (rank_det <= best_k[:, None], 0.0),
        "all 19, ridge by CV (ours)": (ones, ridge),
        "rfe det Q + part bindings (ours)": ((rank_det <= 9) | binding, 0.0),
        "spring (release)": (binding, 0.0),
        "global (release)": None,
    }
    solver = make_solver(template, faces)
    fitted, masks_of = {}, {}
    for name, setting in variants.items():
        if setting is None:
            w, q0 = fit_global(x, q, int(tcfg["pca_components"]), standardize=True)
        else:
            masks_of[name] = setting[0]
            w, q0 = fit_facet_maps(x, q, setting[0], ridge=setting[1])
        fitted[name] = MethodMaps.of(w, q0, collapse(solver, w, q0), template)
    del q
    log(f"[{sex}] {len(variants)} variants fitted and collapsed ({time.perf_counter() - t0:.0f} s)")

    # Table 2, all 19 given: on the validation bodies (the choice) and on the held-out bodies (the report).
    tables = {}
    for split_name, meas, truth in (("validation", meas_va, val_v), ("held-out", meas_te, test_v)):
        x_eval, tables[split_name] = np.asarray(features_of(model, meas)), {}
        for name, maps in fitted.items():
            v = bodies(maps, x_eval)
            mae = np.abs(measure_batch(definition, v) - meas).mean(0)
            tables[split_name][name] = dict(mae=mae, length_average=float(mae[LENGTHS].mean()),
                                            vertex=vertex_errors(v, truth))

    # Locality: one edit at a time from the mean body, the other 18 inputs held.
    base = meas_tr.mean(0)
    inputs = np.stack([base] + [base + delta * (np.arange(19) == N_IDX(k)) for k, delta in EDITS.items()])
    xin = np.asarray(features_of(model, inputs))
    ref = bodies(fitted["rfe det Q, k=9 (paper)"], xin[:1])[0]
    pts = np.asarray(path_points(definition, ref))
    owner = np.asarray(definition.point_measurement)
    region = {k: _near(ref, pts[owner == N_IDX(k)], REGION_M) for k in EDITS}
    locality = {}
    for name, maps in fitted.items():
        v = bodies(maps, xin)
        change = measure_batch(definition, v[1:]) - measure_batch(definition, v[:1])
        rows = []
        for e, (k, delta) in enumerate(EDITS.items()):
            i = N_IDX(k)
            others = np.setdiff1d(LENGTHS, [i])
            disp = np.linalg.norm(v[1 + e] - v[0], axis=1)
            rows.append(dict(edit=k, reached=float(change[e, i] / delta),
                             leak_mean=float(np.abs(change[e, others]).mean()),
                             leak_max=float(np.abs(change[e, others]).max()),
                             outside=float(disp[~region[k]].sum() / max(disp.sum(), 1e-12))))
        locality[name] = rows

    # The facets along each path that keep its measurement.
    centroids = ref[faces].mean(1)
    coverage = {}
    for name, masks in masks_of.items():
        coverage[name] = {n: float(masks[_near(centroids, pts[owner == N_IDX(n)], PATH_M), N_IDX(n)].mean())
                          for n in MEASUREMENT_NAMES[2:] if (owner == N_IDX(n)).any()}
    figure = _mask_figure(ref, faces, {k: masks_of[k] for k in ("rfe det Q, k=9 (paper)", "rfe 9 entries, k=9")})
    log(f"[{sex}] evaluated ({time.perf_counter() - t0:.0f} s)")
    return dict(table=tables["validation"], held_out=tables["held-out"], locality=locality, coverage=coverage,
                figure=figure, best_k=best_k, ridge=ridge, n_train=len(tr), n_val=len(va), n_test=len(te))


def _near(points: np.ndarray, targets: np.ndarray, radius: float) -> np.ndarray:
    from scipy.spatial import cKDTree

    return cKDTree(targets).query(points, distance_upper_bound=radius)[0] < radius


def _mask_figure(v, faces, masks: dict) -> bytes:
    """For each pictured measurement, the bodies coloured by where each variant's masks keep it (red)."""
    counts = np.bincount(faces.ravel(), minlength=len(v))
    images = []
    for n in PICTURED:
        for m in masks.values():
            share = np.bincount(faces.ravel(), weights=np.repeat(m[:, N_IDX(n)].astype(float), 3),
                                minlength=len(v)) / np.maximum(counts, 1)
            colours = (1 - share)[:, None] * np.array([0.75, 0.78, 0.85]) + share[:, None] * np.array([0.85, 0.1, 0.05])
            images.append(render(v, faces, height_px=300, extent=(-0.6, 0.6, -0.05, 2.0), vertex_colors=colours))
    return png(contact_sheet(images))


def report(results: dict, out: Path) -> None:
    names = list(next(iter(results.values()))["table"])
    lines = ["# Selector study", "",
             "Generated by `python benchmarks/selector_study.py`: every variant is fitted on the default model's "
             "training bodies (the default population: Anny's closest body to each real person, "
             "`docs/real_people.md`) less a seeded validation split, measured on that validation split (the "
             "tables below and the choice at the end) and on the model's seeded held-out bodies (the last "
             "column only: the bodies of `docs/results.md`, no part of the choice); see the script's docstring "
             "for the variants and the metrics. Bodies and their measurements are Anny's, so these figures are a best "
             "case: `docs/real_people.md` has the same methods judged on real people's measurements.", ""]
    for sex, r in results.items():
        nselect = {k: v for k, v in results[sex]["coverage"].items()}
        lines += [f"## {sex}: {r['n_train']} fitting, {r['n_val']} validation, {r['n_test']} held-out bodies", "",
                  f"Cross-validation chose k per facet with median {np.median(r['best_k']):.0f} (quartiles "
                  f"{np.percentile(r['best_k'], 25):.0f} to {np.percentile(r['best_k'], 75):.0f}) and a ridge of "
                  f"{r['ridge']} for the all-19 map.", "",
                  "| variant | length avg (mm) | weight (kg) | vertex mean (mm) | vertex p95 (mm) | edit reached, "
                  "mean (min) | leakage mean (max) (mm) | displacement outside region | path facets keeping "
                  "their measurement | held-out length avg (mm) |", "|---|---|---|---|---|---|---|---|---|---|"]
        for name in names:
            t, loc = r["table"][name], r["locality"][name]
            reached = [x["reached"] for x in loc]
            cov = nselect.get(name)
            lines.append(f"| {name} | {t['length_average']:.2f} | {t['mae'][0]:.2f} | {t['vertex'][0]:.2f} | "
                         f"{t['vertex'][1]:.1f} | {100 * np.mean(reached):.0f} % ({100 * min(reached):.0f} %) | "
                         f"{np.mean([x['leak_mean'] for x in loc]):.1f} ({max(x['leak_max'] for x in loc):.1f}) | "
                         f"{100 * np.mean([x['outside'] for x in loc]):.0f} % | "
                         f"{'-' if cov is None else f'{100 * np.mean(list(cov.values())):.0f} %'} | "
                         f"{r['held_out'][name]['length_average']:.2f} |")
        lines += ["", "Per measurement, validation MAE (mm, weight kg):", "",
                  "| measurement | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
        for i, n in enumerate(MEASUREMENT_NAMES):
            lines.append(f"| {n} | " + " | ".join(f"{r['table'][v]['mae'][i]:.2f}" for v in names) + " |")
        lines += ["", "Share of each edit reached on the mesh (the other 18 inputs held):", "",
                  "| edit | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
        for e, (k, delta) in enumerate(EDITS.items()):
            lines.append(f"| {k} +{delta:.0f} mm | " + " | ".join(
                f"{100 * r['locality'][v][e]['reached']:.0f} %" for v in names) + " |")
        det = r["coverage"]["rfe det Q, k=9 (paper)"]
        worst = sorted(det, key=det.get)[:4]
        lines += ["", "Paths whose facets the paper's masks keep least often on this data: "
                  + ", ".join(f"{n} {100 * det[n]:.0f} %" for n in worst)
                  + " (the paper reports 90-100 % on its real data, neck 96 %).", "",
                  f"![masks, {sex}](figures/selector_masks_{sex}.png)", "",
                  f"*{sex}: where the masks keep " + ", ".join(PICTURED) + " (red), each pictured twice: det-Q RFE "
                  "(the paper's), then RFE on the 9 entries.*", ""]
    lines += ["## Choosing the default", ""] + _choice(results)
    out.write_text("\n".join(lines) + "\n")


def _choice(results: dict) -> list[str]:
    """The goal of the issue, judged from the numbers: beat the baselines and no selection, reach 95 % of every
    edit, leak no more than no selection."""
    lines, winners = [], None
    for sex, r in results.items():
        t, loc = r["table"], r["locality"]
        ref = {k: t[k]["length_average"] for k in ("spring (release)", "global (release)", "no selection")}
        leak_free = np.mean([x["leak_mean"] for x in loc["no selection"]])
        ok = set()
        for name in t:
            if name in ref:
                continue
            good = (t[name]["length_average"] < min(ref.values())
                    and min(x["reached"] for x in loc[name]) >= 0.95
                    and np.mean([x["leak_mean"] for x in loc[name]]) <= leak_free)
            if good:
                ok.add(name)
        lines.append(f"- {sex}: variants that beat SPRING, global and no selection on the validation length average, "
                     f"reach at least 95 % of every edit and leak no more than no selection: "
                     f"{', '.join(sorted(ok)) if ok else 'none'}.")
        winners = ok if winners is None else winners & ok
    names = list(next(iter(results.values()))["table"])

    def accuracy(n):  # summed over the sexes, to 0.01 mm: equal variants keep the study's order (simplest first)
        return round(sum(r["table"][n]["length_average"] for r in results.values()), 2)

    if winners:
        best = min((n for n in names if n in winners), key=accuracy)
        lines.append(f"- Both sexes: **{best}** meets every goal with the lowest length average.")
    else:
        reach = [n for n in names if all(min(x["reached"] for x in r["locality"][n]) >= FALLBACK_REACH
                                         for r in results.values())]
        best = min(reach, key=accuracy) if reach else None
        lines.append("- No variant meets every goal on both sexes: the tables above show the trade-off each makes "
                     "(accuracy against the share of an edit reached and the leakage). The rule that decides then: "
                     f"the lowest validation length average among the variants that reach at least "
                     f"{100 * FALLBACK_REACH:.0f} % of every edit on both sexes"
                     + (f": **{best}**." if best else ": none does."))
        if best:
            leak = {n: np.mean([np.mean([x["leak_mean"] for x in r["locality"][n]]) for r in results.values()])
                    for n in names}
            least = min((n for n in names if n != "global (release)"), key=leak.get)
            lines.append(f"- What it gives up: it leaks {leak[best]:.1f} mm on average into the other lengths, "
                         f"against {leak[least]:.1f} mm for the least leaking variant ({least}) and "
                         f"{leak['rfe det Q, k=9 (paper)']:.1f} mm for the paper's Selector.")
    shipped = SHIPPED.get(best) if best else None
    lines.append(f"- jaxbody's default method is `{DEFAULT_METHOD}` ({METHOD_LABELS[DEFAULT_METHOD]})"
                 + (": the variant chosen here." if shipped == DEFAULT_METHOD else
                    f", not the variant chosen here ({best}); change DEFAULT_METHOD in jaxbody/online/maps.py.")
                 + " The paper's method stays available as `rfe`.")
    return lines


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sexes", nargs="+", default=["female", "male"])
    args = ap.parse_args()
    results = {}
    for sex in args.sexes:
        results[sex] = study(sex)
        (ROOT / "docs" / "figures" / f"selector_masks_{sex}.png").write_bytes(results[sex]["figure"])
    report(results, ROOT / "docs" / "selector.md")
    print((ROOT / "docs" / "selector.md").read_text())


if __name__ == "__main__":
    main()
