"""The paper's experiment on the paper's topology: the default population as SPRING meshes.

    python benchmarks/spring_topology.py [--spring-dir ../shared/spring] [--cache DIR] [--n N]

Carries every body of the default (calibrated) population onto the SPRING
topology (12 500 vertices, 25 000 facets) through the shipped Anny -> SPRING
correspondence (``jaxbody/data/anny_to_spring.npz``,
:mod:`jaxbody.data.retopology`), writes them as a SPRING-style folder of OBJ
files (``female/*.obj``, ``male/*.obj``, what a SPRING download unpacks to),
and trains every method on it through the SPRING-format path: a config made
from ``configs/spring.toml`` with ``folder`` pointed there, the release's own
control points, ``body_part.obj`` colours and part bindings read from
``../shared/spring`` as they are. Then:

- the carried bodies measured by the release's control points beside each
  real person's own values (the population is one Anny body per real person),
  and beside the Anny definition's values of the same bodies;
- Table 2 (held-out and training bodies, every method) beside the paper's;
- the paper's two locality edits.

Writes docs/spring_topology.md and docs/results/spring_topology.csv. The OBJ
folder and the models stay in the cache (about 1 GB per sex); a rerun reuses
the folder when its stamp matches.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
CHUNK = 100  # bodies carried per call


def obj_text(vertices: np.ndarray, face_text: str) -> bytes:
    buf = io.StringIO()
    np.savetxt(buf, vertices, fmt="v %.6f %.6f %.6f")
    return (buf.getvalue() + face_text).encode()


def write_folder(folder: Path, sex: str, bodies: np.ndarray, ids, faces: np.ndarray, stamp: str) -> None:
    """The carried bodies as ``folder/sex/<id>.obj``, unless a matching stamp says they are there."""
    from jaxbody.data.atomic import atomic_write_bytes

    out = folder / sex
    stamp_file = out / ".stamp"
    if stamp_file.exists() and stamp_file.read_text() == stamp:
        return
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("*.obj"):
        old.unlink()
    buf = io.StringIO()
    np.savetxt(buf, faces + 1, fmt="f %d %d %d")
    face_text = buf.getvalue()
    for v, name in zip(bodies, ids):
        atomic_write_bytes(out / f"{name}.obj", obj_text(v, face_text))
    stamp_file.write_text(stamp)


def main():
    import jax.numpy as jnp
    from derive_real_people import read_table

    from jaxbody.data.mesh_graph import edges
    from jaxbody.data.mesh_io import read_obj
    from jaxbody.data.retopology import carry_bodies, read_correspondence
    from jaxbody.evaluation.experiments import LENGTHS, locality, table2, test_split
    from jaxbody.evaluation.report import LOCALITY_EDITS, read_paper_table2
    from jaxbody.measurements import MEASUREMENT_NAMES, load_definition, measure_batch
    from jaxbody.model.file import load_model
    from jaxbody.model.maps import METHOD_LABELS, METHODS, PAPER_METHODS
    from jaxbody.training.pipeline import config_dataset, load_config, real_population, train_from_config

    ap = argparse.ArgumentParser()
    ap.add_argument("--spring-dir", default=str(ROOT.parent / "shared" / "spring"))
    ap.add_argument("--cache", default=str(Path.home() / ".cache" / "jaxbody" / "spring_topology"))
    ap.add_argument("--n", type=int, default=None, help="people per sex (all when left out)")
    ap.add_argument("--docs", default=str(ROOT / "docs"))
    args = ap.parse_args()
    spring, cache, docs = Path(args.spring_dir).resolve(), Path(args.cache), Path(args.docs)
    for f in ("female_mean.obj", "body_control_points.txt", "body_part.obj", "female_measurements.csv",
              "male_measurements.csv"):
        if not (spring / f).exists():
            raise SystemExit(f"no {f} in {spring}: pass --spring-dir (the release's files, see ../shared/spring)")
    t_start = time.perf_counter()
    corr_path = ROOT / "jaxbody" / "data" / "anny_to_spring.npz"
    corr = read_correspondence(corr_path)
    sv, sf = read_obj(spring / "female_mean.obj")
    release = load_definition(spring / "body_control_points.txt", mesh=(sv, sf))
    e = edges(sf, len(sv))
    rest = np.linalg.norm(sv[e[:, 0]] - sv[e[:, 1]], axis=1)

    base = load_config("spring")
    train_cfg = dict(base["train"])
    folder = cache / "meshes"
    cfg = {"data": dict(source="spring_folder", folder=str(folder),
                        control_points=str(spring / "body_control_points.txt"),
                        body_parts=str(spring / "body_part.obj")), "train": train_cfg}
    cache.mkdir(parents=True, exist_ok=True)
    cfg_path = cache / "spring_topology.toml"
    cfg_path.write_text("[data]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in cfg["data"].items())
                        + "\n[train]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in train_cfg.items()))

    people, stretch, timings = {}, {}, {}
    for sex in train_cfg.get("sexes", ["female", "male"]):
        t0 = time.perf_counter()
        table = read_table(spring / f"{sex}_measurements.csv")
        rows = np.arange(len(table)) if args.n is None else np.arange(min(args.n, len(table)))
        ds = real_population(sex, rows=rows, progress=False)
        carried = np.concatenate([np.asarray(carry_bodies(corr, jnp.asarray(ds.vertices[i:i + CHUNK])))
                                  for i in range(0, len(ds), CHUNK)])
        ratio = np.linalg.norm(carried[:, e[:, 0]] - carried[:, e[:, 1]], axis=-1) / rest
        stretch[sex] = (float(np.median(ratio)), float(np.percentile(ratio, 99.9)), float((ratio > 3).mean()))
        anny = np.asarray(measure_batch(load_definition("anny", sex=sex), ds.vertices))
        people[sex] = dict(real=table[rows], anny=anny,
                           spring=np.asarray(measure_batch(release, carried)))
        stamp = hashlib.sha256(open(corr_path, "rb").read() + ds.content_hash.encode()).hexdigest()
        write_folder(folder, sex, carried, ds.ids, sf, stamp)
        timings[f"{sex}: synthesize, carry, write"] = time.perf_counter() - t0
        print(f"[{sex}] {len(ds)} bodies on the SPRING topology ({timings[f'{sex}: synthesize, carry, write']:.0f} s)")

    t0 = time.perf_counter()
    paths = train_from_config(cfg_path, cache / "models", progress=False)
    timings["training (both sexes, through configs/spring.toml's path)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    models = {m.sex: m for m in map(load_model, paths)}
    paper_path = spring.parent / "paper" / "table2.csv"
    paper = read_paper_table2(paper_path) if paper_path.exists() else None
    rows_out, loc_rows, csv_rows = {}, [], []
    for sex, model in models.items():
        ds = config_dataset(load_config(cfg_path), sex, progress=False)[0]
        test = test_split(model, ds)
        rows_out[sex] = table2(model, test, np.asarray(model.train_measurements)[:300])
        rows, _ = locality(model, LOCALITY_EDITS)
        loc_rows += [dict(r, sex=sex) for r in rows]
    timings["evaluation"] = time.perf_counter() - t0

    lines = [
        "# The paper's experiment on the paper's topology",
        "",
        f"Every number here comes from one run of `python benchmarks/spring_topology.py` "
        f"({time.perf_counter() - t_start:.0f} s on this 2-core CPU). The default population (Anny's closest body "
        "to each real person of the release's tables, `docs/real_people.md`) is carried onto the SPRING topology "
        f"({len(sv)} vertices, {len(sf)} facets) through the shipped correspondence `jaxbody/data/anny_to_spring.npz` "
        "(`tools/derive_spring_correspondence.py`: each SPRING vertex a fixed place on Anny's surface, from two "
        "registrations of Anny to the release's mean female: the conformed one of the definition transfer for the "
        "body, an unconformed one for the arms, where conforming crushed Anny's forearms onto SPRING's bent ones), "
        "written as a SPRING-style OBJ folder, and trained through the SPRING-format path (`configs/spring.toml`'s "
        "settings, the release's control points, `body_part.obj` colours and part bindings, as they are). Lengths "
        "in mm, weight in kg.",
        "",
        "## The carried bodies",
        "",
        "SPRING edge lengths of the carried bodies against the release's mean female (a carried body is a "
        "reshaped mean, so most edges stay near 1; edges stretched over 3x mark where the correspondence tears):",
        "",
        "| sex | bodies | median edge ratio | 99.9th percentile | edges over 3x |",
        "|---|---|---|---|---|",
    ]
    for sex, (med, p999, over) in stretch.items():
        lines.append(f"| {sex} | {len(people[sex]['real'])} | {med:.3f} | {p999:.2f} | {100 * over:.3f} % |")
    lines += ["", "Each carried body measured by the release's control points, against the real person it was "
              "calibrated to (mean absolute difference per person), beside the same body measured by jaxbody's "
              "Anny definition (whose wrist and sleeve paths are Anny's own, `docs/definition_transfer.md`). The "
              "release's numbers of real people come from their own SPRING meshes, so this column is what a SPRING "
              "user of these bodies would read:", "",
              "| measurement | " + " | ".join(f"{s}: Anny definition vs real | {s}: release's control points vs real "
                                             f"| {s}: release minus Anny (mean)" for s in people) + " |",
              "|---|" + "---|---|---|" * len(people)]
    for m, name in enumerate(MEASUREMENT_NAMES):
        cells = []
        for s, p in people.items():
            cells += [f"{np.abs(p['anny'][:, m] - p['real'][:, m]).mean():.1f}",
                      f"{np.abs(p['spring'][:, m] - p['real'][:, m]).mean():.1f}",
                      f"{(p['spring'][:, m] - p['anny'][:, m]).mean():+.1f}"]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    cells = []
    for s, p in people.items():
        cells += [f"{np.abs(p['anny'] - p['real'])[:, LENGTHS].mean():.1f}",
                  f"{np.abs(p['spring'] - p['real'])[:, LENGTHS].mean():.1f}", ""]
    lines += ["| length average | " + " | ".join(cells) + " |", ""]

    lines += ["## Table 2 on the SPRING topology", "",
              "Mean absolute error between the requested measurements and those of the rebuilt mesh, measured by "
              "the release's control points; held-out bodies are each model's seeded 10 % split. The paper's "
              "columns are its own Table 2 (its training bodies, SPRING meshes of CAESAR people)"
              + ("" if paper else ": not found in this run (`../shared/paper/table2.csv`)") + ".", ""]
    for sex, rows in rows_out.items():
        lines += [f"### {sex}", "", "| case | method | length avg (mm) | weight (kg) | vertex mean (mm) |",
                  "|---|---|---|---|---|"]
        for r in rows:
            vm = f"{r['vertex_mean']:.1f}" if "vertex_mean" in r else "-"
            lines.append(f"| {r['case']} | {r['method']} | {r['length_average']:.2f} | {r['mae'][0]:.2f} | {vm} |")
            csv_rows.append((sex, r["method"], r["case"], r["length_average"], *r["mae"]))
        per = {(r["method"], r["case"]): r["mae"] for r in rows}
        head = [f"{m} held-out" for m in METHODS] + [f"{m} training" for m in METHODS]
        cols = [(m, "test, all 19") for m in METHODS] + [(m, "training, all 19") for m in METHODS]
        if paper:
            head += [f"{m} paper" for m in PAPER_METHODS]
        lines += ["", "| measurement | " + " | ".join(head) + " |", "|---|" + "---|" * len(head)]
        for i, name in enumerate(MEASUREMENT_NAMES):
            cells = [f"{per[c][i]:.2f}" for c in cols]
            if paper:
                cells += [f"{paper[(m, sex)][i]:.1f}" for m in PAPER_METHODS]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        avg = [f"{per[c][LENGTHS].mean():.2f}" for c in cols]
        if paper:
            avg += [f"{paper[(m, sex)][LENGTHS].mean():.1f}" for m in PAPER_METHODS]
        lines += ["| length average | " + " | ".join(avg) + " |", ""]
        held = {m: per[(m, "test, all 19")][LENGTHS].mean() for m in METHODS}
        train_avg = {m: per[(m, "training, all 19")][LENGTHS].mean() for m in METHODS}
        best = min(held, key=held.get)
        note = (f"- {sex}: lowest held-out length average {METHOD_LABELS[best]} (`{best}`, {held[best]:.2f} mm); "
                f"RFE-local {held['rfe']:.2f} held-out / {train_avg['rfe']:.2f} training")
        if paper:
            note += (f" against the paper's {paper[('rfe', sex)][LENGTHS].mean():.1f}; SPRING {held['spring']:.2f} / "
                     f"{train_avg['spring']:.2f} against {paper[('spring', sex)][LENGTHS].mean():.1f}; global "
                     f"{held['global']:.2f} / {train_avg['global']:.2f} against "
                     f"{paper[('global', sex)][LENGTHS].mean():.1f}")
        lines += [note + ".", ""]

    lines += ["## Locality on the SPRING topology (the paper's Figs. 3 and 4)", "",
              "| sex | edit | method | achieved (mm) | other lengths: mean abs change (mm) | max abs change (mm) |",
              "|---|---|---|---|---|---|"]
    for r in loc_rows:
        lines.append(f"| {r['sex']} | {r['edit']} +{r['delta']:.0f} mm | {r['method']} | {r['achieved']:+.1f} | "
                     f"{r['others_mean_abs']:.1f} | {r['others_max_abs']:.1f} ({r['worst_other']}) |")
    lines += ["", "## What differs from the paper", "",
              "The bodies are Anny's (one per real person, calibrated on the Anny definition's measurements and "
              "carried), not SPRING's registrations of CAESAR scans: their shape variation is Anny's, narrower than "
              "real people's (the population's std ratios in `docs/real_people.md`), and the carried arms come from "
              "a registration about 10 mm from SPRING's surface. The paper rebuilds its training bodies; the "
              "training columns are the like-for-like ones, the held-out columns what a new person gets.", "",
              "## Time", "", "| stage | seconds |", "|---|---|"]
    lines += [f"| {k} | {v:.0f} |" for k, v in timings.items()] + [""]
    (docs / "results").mkdir(parents=True, exist_ok=True)
    with open(docs / "results" / "spring_topology.csv", "w") as fh:
        fh.write("sex,method,case,length_average_mm," + ",".join(MEASUREMENT_NAMES) + "\n")
        for r in csv_rows:
            fh.write(f'{r[0]},{r[1]},"{r[2]}",{r[3]:.3f},' + ",".join(f"{v:.3f}" for v in r[4:]) + "\n")
    out = docs / "spring_topology.md"
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out} ({time.perf_counter() - t_start:.0f} s)")


if __name__ == "__main__":
    main()
