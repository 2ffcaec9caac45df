"""Running every experiment and writing ``docs/results.md``, its CSV files and figures.

Every figure and every conclusion sentence of the report is computed from the
numbers of the run that writes it. Where the paper's own Table 2 is at hand
(``../shared/paper/table2.csv`` in a checkout), it is set beside ours.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from jaxbody.evaluation.experiments import LENGTHS, locality, refinement_study, table2, test_split
from jaxbody.evaluation.figures import locality_figure, teaser
from jaxbody.measurements.names import MEASUREMENT_NAMES
from jaxbody.model.maps import DEFAULT_METHOD, METHOD_LABELS, METHODS, PAPER_METHODS

__all__ = ["run_evaluation", "read_paper_table2", "LOCALITY_EDITS"]

LOCALITY_EDITS = {"gluteal_hip": 120.0, "chest": 100.0}  # mm, from the mean body (the paper's Figs. 3 and 4)


def read_paper_table2(path: str | Path) -> dict[tuple[str, str], np.ndarray]:
    """The paper's Table 2 from its CSV transcription: {(method, sex): (19,) MAE in MEASUREMENT_NAMES order}."""
    with open(path, newline="") as fh:
        rows = {r["measurement"]: r for r in csv.DictReader(fh)}
    missing = sorted(set(MEASUREMENT_NAMES) - set(rows))
    if missing:
        raise ValueError(f"{path} lacks the rows {missing}")
    out = {}
    for method in PAPER_METHODS:
        for sex in ("female", "male"):
            out[(method, sex)] = np.array([float(rows[n][f"{method}_{sex}"]) for n in MEASUREMENT_NAMES])
    return out


def _fmt(x, nd=1):
    return f"{x:.{nd}f}"


def run_evaluation(models: dict, datasets: dict, docs: str | Path, *, n_train: int = 300, n_refine: int = 30,
                   command: str = "python benchmarks/evaluate.py", paper_table: str | Path | None = None,
                   log=print) -> Path:
    """Run every experiment and write ``docs/results.md``, ``docs/results/*.csv`` and figures."""
    docs = Path(docs)
    paper = read_paper_table2(paper_table) if paper_table and Path(paper_table).exists() else None
    (docs / "results").mkdir(parents=True, exist_ok=True)
    (docs / "figures").mkdir(parents=True, exist_ok=True)
    all_rows, loc_rows, refine_rows, teasers = [], [], {}, {}
    for sex, model in models.items():
        test = test_split(model, datasets[sex])
        log(f"[{sex}] Table 2 on {len(test)} held-out bodies")
        train = np.asarray(model.train_measurements)[:n_train]
        all_rows += table2(model, test, train)
        log(f"[{sex}] locality")
        rows, bodies = locality(model, LOCALITY_EDITS)
        loc_rows += [dict(r, sex=sex) for r in rows]
        for edit in LOCALITY_EDITS:
            (docs / "figures" / f"locality_{edit}_{sex}.png").write_bytes(locality_figure(model, bodies, edit))
        png, used = teaser(model)
        (docs / "figures" / f"teaser_{sex}.png").write_bytes(png)
        teasers[sex] = used
        log(f"[{sex}] refinement on {n_refine} held-out bodies")
        refine_rows[sex] = refinement_study(model, test, min(n_refine, len(test)))

    with open(docs / "results" / "table2.csv", "w") as fh:
        fh.write("sex,method,case,n,length_average_mm,vertex_mean_mm,vertex_p95_mm," + ",".join(MEASUREMENT_NAMES)
                 + "\n")
        for r in all_rows:
            fh.write(f'{r["sex"]},{r["method"]},"{r["case"]}",{r["n"]},{r["length_average"]:.3f},'
                     f'{r.get("vertex_mean", float("nan")):.3f},{r.get("vertex_p95", float("nan")):.3f},'
                     + ",".join(f"{v:.3f}" for v in r["mae"]) + "\n")
    with open(docs / "results" / "locality.csv", "w") as fh:
        fh.write("sex,edit,delta_mm,method,achieved_mm," + ",".join(f"change_{n}" for n in MEASUREMENT_NAMES) + "\n")
        for r in loc_rows:
            fh.write(f'{r["sex"]},{r["edit"]},{r["delta"]},{r["method"]},{r["achieved"]:.2f},'
                     + ",".join(f"{v:.2f}" for v in r["change"]) + "\n")

    lines = [
        "# Results: the paper's experiments on the default data",
        "",
        f"Every number and figure here comes from one run of `{command}` (models: the default ones, "
        "trained by `jaxbody train`; held-out bodies: each model's seeded 10 % "
        "test split, re-synthesized and checked against the model's dataset hash). Lengths in mm, weight in kg. "
        "CSV files: `docs/results/`.",
        "",
        "Methods: `rfe` is the paper's RFE-local; `spring` and `global` are the two baselines as the Zeng, Fu and "
        "Chao release builds them (SPRING: the release's part bindings, each facet bound to the union of its three "
        "vertices' parts' measurements; global: every deformation entry standardized before a 10-component PCA); "
        "`global_raw` is our variant of the global map, a PCA of the raw entries; `local_all`, ours and the "
        "default method (chosen in `docs/selector.md`), fits each facet's map on all 19 measurements.",
        "",
        *_paper_paragraph(paper),
        "## Table 2: rebuilding bodies from their measurements",
        "",
        "Mean absolute error between the requested measurements and those of the rebuilt mesh; `length avg` "
        "averages the 18 lengths. Vertex error: per-vertex distance to the true held-out mesh.",
        "",
    ]
    for sex in models:
        lines += [f"### {sex}", "",
                  "| case | method | length avg (mm) | weight (kg) | vertex mean (mm) | vertex p95 (mm) |",
                  "|---|---|---|---|---|---|"]
        for r in (r for r in all_rows if r["sex"] == sex):
            vm = _fmt(r["vertex_mean"]) if "vertex_mean" in r else "-"
            vp = _fmt(r["vertex_p95"]) if "vertex_p95" in r else "-"
            lines.append(f"| {r['case']} | {r['method']} | {_fmt(r['length_average'], 2)} | {_fmt(r['mae'][0], 2)} "
                         f"| {vm} | {vp} |")
        lines += ["", "Per measurement, all 19 given (MAE): held-out bodies, training bodies"
                  + (", and the paper's Table 2 (its training bodies, SPRING meshes of CAESAR people)" if paper else "")
                  + ":", ""]
        cols = [(m, "test, all 19") for m in METHODS] + [(m, "training, all 19") for m in METHODS]
        head = [f"{m} held-out" for m in METHODS] + [f"{m} training" for m in METHODS]
        if paper:
            head += [f"{m} paper" for m in PAPER_METHODS]
        lines += ["| measurement | " + " | ".join(head) + " |", "|---|" + "---|" * len(head)]
        per = {(r["method"], r["case"]): r["mae"] for r in all_rows if r["sex"] == sex}
        for i, name in enumerate(MEASUREMENT_NAMES):
            cells = [_fmt(per[c][i], 2) for c in cols if c in per]
            if paper:
                cells += [_fmt(paper[(m, sex)][i], 1) for m in PAPER_METHODS]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        avg = [_fmt(per[c][LENGTHS].mean(), 2) for c in cols if c in per]
        if paper:
            avg += [_fmt(paper[(m, sex)][LENGTHS].mean(), 1) for m in PAPER_METHODS]
        lines += ["| length average | " + " | ".join(avg) + " |", ""]

    goal_lines = []
    for sex in models:
        per = {r["method"]: r["length_average"] for r in all_rows if r["sex"] == sex and r["case"] == "test, all 19"}
        ok = per["rfe"] < per["spring"] and per["rfe"] < per["global"] and per["rfe"] <= 8.0
        goal_lines.append(
            f"- {sex}: RFE-local {per['rfe']:.2f} mm, SPRING {per['spring']:.2f} mm, global {per['global']:.2f} mm "
            f"on held-out bodies: goal (RFE-local below both baselines and at most 8 mm) "
            f"{'**met**' if ok else '**missed**'}.")
        if DEFAULT_METHOD != "rfe" and DEFAULT_METHOD in per:
            d = per[DEFAULT_METHOD]
            ok = d < per["spring"] and d < per["global"] and d <= 8.0
            goal_lines.append(
                f"- {sex}: the default method, {METHOD_LABELS[DEFAULT_METHOD]} (`{DEFAULT_METHOD}`, chosen in "
                f"`docs/selector.md`), {d:.2f} mm: the same goal {'**met**' if ok else '**missed**'}.")
    lines += ["## Goal", ""] + goal_lines + [""]

    lines += ["## Locality (the paper's Figs. 3 and 4)", "",
              "From the mean body, one measurement changed with all other inputs fixed. `achieved` is the change "
              "of the edited measurement on the mesh; the others should stay put.", "",
              "| sex | edit | method | achieved (mm) | other lengths: mean abs change (mm) | max abs change (mm) |",
              "|---|---|---|---|---|---|"]
    for r in loc_rows:
        lines.append(f"| {r['sex']} | {r['edit']} +{r['delta']:.0f} mm | {r['method']} | {r['achieved']:+.1f} | "
                     f"{r['others_mean_abs']:.1f} | {r['others_max_abs']:.1f} ({r['worst_other']}) |")
    lines.append("")
    for sex in models:
        for edit, delta in LOCALITY_EDITS.items():
            order = ", ".join(METHOD_LABELS[m] for m in METHODS)
            lines += [f"![{edit} edit, {sex}: {order}; red = most displaced](figures/locality_{edit}_{sex}.png)", "",
                      f"*{sex}, {edit} +{delta:.0f} mm: left to right {order}, coloured by per-vertex displacement "
                      f"from each method's mean body (grey: none, red: the largest of the {len(METHODS)}).*", ""]
    lines += ["## Teaser: one parameter at +3 std", ""]
    for sex, used in teasers.items():
        lines += [f"![teaser {sex}](figures/teaser_{sex}.png)", "",
                  f"*{sex}, RFE-local: the mean body, then " + ", ".join(f"{n} = {v:.0f}" for n, v in used)
                  + " (each at +3 std, the others imputed).*", ""]

    lines += ["## Measurement-exact refinement (beyond the paper)", "",
              "Levenberg-Marquardt (Optimistix) over the 19 features plus a smooth residual (24 mesh Laplacian "
              "modes per coordinate), from the RFE-local body, on the first held-out bodies.", "",
              "| sex | bodies | variant | length avg MAE (mm) | weight MAE (kg) | vertex mean (mm) | vertex p95 (mm) |",
              "|---|---|---|---|---|---|---|"]
    for sex, r in refine_rows.items():
        for label in ("RFE-local", "RFE-local + refinement"):
            x = r[label]
            lines.append(f"| {sex} | {r['n']} | {label} | {x['length_average']:.3f} | {x['mae'][0]:.3f} | "
                         f"{x['vertex'][0]:.2f} | {x['vertex'][1]:.2f} |")
    lines.append("")
    for sex, r in refine_rows.items():
        a, b = r["RFE-local"], r["RFE-local + refinement"]
        worse = 100 * (b["vertex"][0] / a["vertex"][0] - 1)
        ok = b["length_average"] <= 1.0 and worse <= 5.0
        lines.append(f"- {sex}: refined length-average MAE {b['length_average']:.3f} mm, vertex error "
                     f"{worse:+.1f} % vs unrefined; {r['converged']} of {r['n']} solves converged; "
                     f"{r['seconds_per_body']:.1f} s per body. Goal (<= 1 mm, vertex error at most 5 % worse) "
                     f"{'**met**' if ok else '**missed**'}.")
    path = docs / "results.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _paper_paragraph(paper) -> list[str]:
    if paper is None:
        return ["The paper's own Table 2 is not beside these numbers in this run: its transcription "
                "(`../shared/paper/table2.csv`, beside a checkout) was not found.", ""]
    return ["The paper's own Table 2 (Zeng, Fu and Chao 2017; from `../shared/paper/table2.csv`) stands beside "
            "ours in the per-measurement tables. It differs in what it measures: the paper rebuilds its training "
            "bodies (1531 women, 1517 men of SPRING, CAESAR people, 12 500 vertices) and measures them with the "
            "release's control points; ours are Anny bodies measured with jaxbody's Anny definition, held out "
            "and training. Read it as a reference, not a like-for-like comparison; `docs/spring_topology.md` "
            "runs the same experiment on the paper's topology (the population carried onto SPRING's mesh, "
            "measured by the release's control points).", ""]
