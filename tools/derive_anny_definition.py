"""Derive the Anny-topology measurement definitions, one a sex, from the SPRING release's (writes ``anny*.npz``).

    python tools/derive_anny_definition.py [--spring-dir ../shared/spring]

The 19 measurements mean what the release's control points
(``body_control_points.txt``, MIT, Copyright (c) 2019 Yanhong Zeng) mean: they
are carried onto Anny by correspondence, not re-invented, from the release's
mean mesh of each sex (``female_mean.obj``, ``male_mean.obj``: the same
SPRING topology, so the same control points), since a woman's and a man's
surfaces put the same control point at different places of Anny's body.

1. Registration: the release's mean mesh of the sex (SPRING topology) is
   sampled as 30000 surface points and fitted by ``fit_scan`` with the trained
   default model of that sex (Anny topology, posed by Anny's skeleton: each
   shoulder, elbow, hip and knee, then the body conformed onto the points; the
   shipped definitions were registered when the fit turned only the arms about
   the shoulders and the legs about the hips). Needs the default
   models, and the result depends on them: they were trained with the previous
   definitions (a cycle, see benchmarks/regenerate.py), so after this script
   the shipped real-people fit (``tools/derive_real_people.py``), the default
   models and the docs must be regenerated with its output.
2. Each control point of each path (its position on the mean mesh) goes to its
   closest point on the registered Anny body's surface, stored as barycentric
   weights of that Anny triangle (``jaxbody.measurements.transfer``). Loop
   planes (the tape variant) are taken on Anny's mean adult of the sex.
3. Three paths are not carried: the wrist loop and the two sleeve lengths.
   The registration is loosest on the arms and hands: the fit cannot bend
   wrists or fingers, the SPRING hand lies tens of millimetres off Anny's,
   and Anny's arms cannot take the mean mesh's length; carried, the sleeve
   paths end on Anny's fingers and the wrist loop runs onto the base of the
   thumb (the last tables of docs/definition_transfer.md). They stay Anny's
   own paths on the mean adult of the sex, placed by the same guide the
   release follows (``tools/anny_native_paths.py``: cervicale over the
   shoulder point and down the outside of the arm to the wrist; the loop
   perpendicular to the forearm at the wrist joint).
4. Height and weight keep their meaning on Anny: standing height (the mesh's
   z-extent) and enclosed volume (eyes and tongue excluded) x 1026 kg/m^3.

A second, independent registration (other surface samples, another placement,
another of the model's bodies) gives a second definition; both are measured on
the registered bodies and on Anny bodies of both sexes, to show how stable the
transfer is. Writes ``jaxbody/measurements/anny.npz`` (female, named
``anny-female``) and ``anny_male.npz`` (``anny-male``),
``tests/data/definition_registration_female.npz`` and ``..._male.npz`` (the
registered bodies, for the tests; ``spring_mean_on_anny.npz`` is an earlier
registration, kept as the anchor of the shipped SPRING correspondence,
``tools/derive_spring_correspondence.py``) and ``docs/definition_transfer.md``.
About 5 minutes.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
NATIVE = ("wrist", "neck_shoulder_elbow_wrist", "shoulder_to_midhand")  # not carried: see the module docstring
GAP_MM = 10.0  # a control point that moved farther than this to reach Anny lies where the registration is loose


def registration(model, spring_v, spring_f, main_faces, *, seed, angle, shift, method):
    """The SPRING mean fitted on the Anny topology, in the SPRING mesh's frame, then laid onto its surface.

    ``fit_scan`` places and shapes the body (7 mm RMS from the mean mesh: the model cannot take its shape);
    ``nonrigid_registration.tighten`` then moves it smoothly onto the surface (about 1 mm), so a control point's
    closest point on Anny is the same place of the body, not the far side of a fold.
    Returns (vertices, fit, seconds, tightened RMS in mm).
    """
    import trimesh
    from nonrigid_registration import tighten

    from jaxbody.inverse.fit import fit_scan

    pts = trimesh.sample.sample_surface(trimesh.Trimesh(spring_v, spring_f, process=False), 30000, seed=seed)[0]
    r = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    t0 = time.perf_counter()
    fit = fit_scan(model, pts @ r.T + shift, method=method, seed=seed)
    body, rms = tighten((fit.vertices - shift) @ r, main_faces, spring_v, spring_f, seed=seed)
    return body, fit, time.perf_counter() - t0, rms


def height_and_weight(faces, main_faces, n_vertices):
    """The Anny definition's non-path part: standing height and volume x 1026 kg/m^3."""
    from jaxbody.data.mesh_graph import closed_surface
    from jaxbody.measurements.definition import MeasurementDefinition
    from jaxbody.measurements.names import MEASUREMENT_NAMES

    kinds = tuple({"height": "vertical_extent", "weight": "volume"}.get(k, "open") for k in MEASUREMENT_NAMES)
    return MeasurementDefinition(
        point_vertices=np.zeros((1, 3), np.int32), point_weights=np.array([[1.0, 0, 0]], np.float32),
        point_next=np.zeros(1, np.int32), point_measurement=np.zeros(1, np.int32),
        plane_basis=np.zeros((19, 2, 3), np.float32), volume_faces=closed_surface(main_faces, n_vertices),
        n_vertices=n_vertices, kinds=kinds, density=1026.0, topology="anny")


def native_paths(names, sex):
    """Anny's own paths of these measurements on the mean adult of the sex (tools/anny_native_paths.py)."""
    import anny_native_paths

    from jaxbody.measurements import MEASUREMENT_NAMES

    v, bones, labels, faces, main_faces = anny_native_paths.anny_reference(sex)
    own = anny_native_paths.derive(v, faces, bones, labels, main_faces)
    pm = np.asarray(own.point_measurement)
    out = {}
    for k in names:
        on = pm == MEASUREMENT_NAMES.index(k)
        out[MEASUREMENT_NAMES.index(k)] = (np.asarray(own.point_vertices)[on], np.asarray(own.point_weights)[on])
    return out


MEAN_OBJ = {"female": "female_mean.obj", "male": "male_mean.obj"}
OUT = {"female": ("anny.npz", "definition_registration_female.npz"),
       "male": ("anny_male.npz", "definition_registration_male.npz")}
RUNS = (("A", dict(seed=0, angle=0.8, shift=np.array([0.4, -0.3, 0.1]), method="rfe")),
        ("B", dict(seed=5, angle=-2.2, shift=np.array([-0.2, 0.5, 0.0]), method="local_all")))
OWN_SEED = {"female": 901, "male": 902}  # Anny bodies apart from training's seeds
GOAL_MM = 3.0  # issue 27: each mean measured by the release's points and by the carried definition, on average


def derive(sex, spring, faces, main_faces, keep, bodies, own_bodies):
    """One sex's definition: two registrations of the release's mean of that sex, carried; the rows of its table."""
    from jaxbody.data import synth
    from jaxbody.data.mesh_io import read_obj
    from jaxbody.measurements import MEASUREMENT_NAMES, load_definition, measure, measure_batch
    from jaxbody.measurements.definition import save_definition
    from jaxbody.measurements.measure import path_points
    from jaxbody.measurements.transfer import carry_definition
    from jaxbody.model.file import load_model

    sv, sf = read_obj(spring / MEAN_OBJ[sex])
    sv = np.asarray(sv, np.float64)
    release = load_definition(spring / "body_control_points.txt", mesh=(sv, sf))
    release_values = np.asarray(measure(release, sv.astype(np.float32)), np.float64)
    model = load_model(sex=sex)
    reference = synth.mean_body(sex)
    native = native_paths(NATIVE, sex)
    runs = {}
    for name, kw in RUNS:
        body, fit, seconds, rms = registration(model, sv, sf, main_faces, **kw)
        definition, report = carry_definition(release, sv, sf, body, main_faces, keep, reference_vertices=reference,
                                             native=native)
        definition = dataclasses.replace(definition, name=f"anny-{sex}")
        runs[name] = dict(body=body, fit=fit, seconds=seconds, rms=rms, definition=definition, report=report)
        print(f"{sex} registration {name}: fit residual {fit.residual_mm:.2f} mm, tightened {rms:.2f} mm, "
              f"{seconds:.0f} s")
    a, b = runs["A"], runs["B"]
    # The evidence for keeping Anny's own paths: the same paths carried point by point.
    plain, _ = carry_definition(release, sv, sf, a["body"], main_faces, keep, reference_vertices=reference)
    points = np.asarray(path_points(plain, reference.astype(np.float32)))
    seg = np.linalg.norm(points[np.asarray(plain.point_next)] - points, axis=1)
    plain_own, native_own = (np.asarray(measure_batch(d, own_bodies)).mean(0) for d in (plain, a["definition"]))
    real = np.loadtxt(spring / f"{sex}_measurements.csv", delimiter=",", skiprows=1)
    header = (spring / f"{sex}_measurements.csv").read_text().split("\n", 1)[0].split(",")
    native_rows = []
    for k in NATIVE:
        m = MEASUREMENT_NAMES.index(k)
        native_rows.append((k, release_values[m], float(measure(plain, a["body"].astype(np.float32))[m]),
                            float(measure(a["definition"], a["body"].astype(np.float32))[m]),
                            plain_own[m], native_own[m], real[:, header.index(k)].mean(),
                            1000 * seg[np.asarray(plain.point_measurement) == m].max()))
    definition_file, body_file = OUT[sex]
    save_definition(a["definition"], ROOT / "jaxbody" / "measurements" / definition_file, meta=dict(
        derived_by="tools/derive_anny_definition.py", sex=sex,
        reference=f"SPRING release control points (MIT, (c) 2019 Yanhong Zeng) carried onto Anny by registration "
                  f"to the release's mean {sex} mesh"))
    (ROOT / "tests" / "data").mkdir(parents=True, exist_ok=True)
    np.savez_compressed(ROOT / "tests" / "data" / body_file,
                        vertices=a["body"].astype(np.float32), release_values=release_values.astype(np.float32),
                        attribution=np.array(f"Anny body registered to the mean {sex} mesh of the SPRING release "
                                             "of Zeng, Fu and Chao (MIT, (c) 2019 Yanhong Zeng)"))
    # Stability: both registrations' definitions on the same Anny bodies (seeds apart from training).
    on_a = np.asarray(measure_batch(a["definition"], bodies))
    spread = np.abs(on_a - np.asarray(measure_batch(b["definition"], bodies))).mean(0)
    rows = []
    for m, k in enumerate(MEASUREMENT_NAMES):
        rep = a["report"].get(m)
        ga = rep["gap"] * 1000 if rep else np.zeros(0)
        rows.append(dict(name=k, release=release_values[m],
                         a=float(measure(a["definition"], a["body"].astype(np.float32))[m]),
                         b=float(measure(b["definition"], b["body"].astype(np.float32))[m]),
                         gap=f"{ga.mean():.1f} / {ga.max():.1f}" if len(ga) else "-",
                         gap_max=ga.max() if len(ga) else 0.0,
                         spread=spread[m], scale=on_a.std(0)[m], how=rep["how"] if rep else "kept (Anny's own)"))
    return dict(sex=sex, n_vertices=len(sv), runs=runs, rows=rows, native_rows=native_rows,
                definition=a["definition"])


def report(results, bodies_per_sex):
    """docs/definition_transfer.md: both sexes' tables, the goal line first."""
    from jaxbody.measurements import MEASUREMENT_NAMES, measure_batch

    lines = ["# The release's measurement definitions on Anny", "",
             "Generated by `python tools/derive_anny_definition.py`. For each sex, the SPRING release's mean mesh "
             "(`../shared/spring/female_mean.obj`, `male_mean.obj`, 12500 vertices) was registered on the Anny "
             "topology twice, independently, with the default model of that sex: A (30000 surface points, seed 0, "
             "turned 0.8 rad, the RFE body) and B (other points, seed 5, turned -2.2 rad, the all-measurement "
             "body); each fit poses the body by Anny's skeleton (each shoulder, elbow, hip and knee) and conforms "
             "the body onto the points. Every control point of `body_control_points.txt` then goes to its closest "
             "point on the registered Anny surface (barycentric weights on that triangle, facing the way the release's "
             "surface faces there); loop planes (the tape variant) are taken on Anny's mean adult of the sex. The "
             "wrist loop and the two sleeve lengths are not carried but kept as Anny's own paths, placed on Anny's "
             "mean adult of the sex (`tools/anny_native_paths.py`; why: the last tables). Definition A of each sex "
             "is the one shipped (`jaxbody/measurements/anny.npz`, female; `anny_male.npz`, male; named "
             "`anny-female` / `anny-male` in the file and in every model file trained with it); "
             "`load_definition('anny', sex=...)` reads them. Height is Anny's standing height (z-extent) and "
             "weight its enclosed volume x 1026 kg/m^3, as in the release.", "",
             "## The goal: each mean measured both ways", "",
             "Each SPRING mean measured by the release's control points, beside Anny's registered body (A) measured "
             "by the carried definition: the mean absolute difference over the 18 lengths (the goal: at most "
             f"{GOAL_MM:.0f} mm on average), over the 14 carried paths alone, the largest, and the weight. The "
             "registration is `fit_scan` (the model's closest body, 7 mm RMS from the mean mesh) tightened by a "
             "smooth non-rigid ICP onto its surface (`tools/nonrigid_registration.py`; RMS from 20000 surface samples "
             "of the mean mesh). Height is Anny's stature (z-extent), the release's the distance of a crown vertex "
             "from a heel vertex, which on the male mean lies 15 mm below its z-extent: a difference of meaning, not "
             "of registration.", "",
             "| sex | registration A: fit, tightened (RMS mm), s | B: fit, tightened, s | mean abs difference, 18 "
             "lengths (mm) | 14 carried paths (mm) | largest (mm) | weight, release / carried (kg) | goal |",
             "|---|---|---|---|---|---|---|---|"]
    for r in results:
        a, b = r["runs"]["A"], r["runs"]["B"]
        d = np.array([abs(row["a"] - row["release"]) for row in r["rows"][1:]])
        carried = np.array([abs(row["a"] - row["release"]) for row in r["rows"][2:] if row["name"] not in NATIVE])
        worst = r["rows"][1 + int(d.argmax())]["name"]
        lines.append(f"| {r['sex']} | {a['fit'].residual_mm:.1f}, {a['rms']:.2f}, {a['seconds']:.0f} | "
                     f"{b['fit'].residual_mm:.1f}, {b['rms']:.2f}, {b['seconds']:.0f} | {d.mean():.2f} | "
                     f"{carried.mean():.2f} | {d.max():.1f} ({worst}) | "
                     f"{r['rows'][0]['release']:.1f} / {r['rows'][0]['a']:.1f} | "
                     f"{'met' if d.mean() <= GOAL_MM else 'missed'} |")
    female, male = (r["definition"] for r in results)
    lines += ["", "The two sexes' definitions on the same Anny bodies (30 of each sex, seeds apart from training): "
              "mean of male definition minus female definition (mm), by the sex of the body:", "",
              "| measurement | on women | on men |", "|---|---|---|"]
    diff = {sex: np.asarray(measure_batch(male, v)) - np.asarray(measure_batch(female, v))
            for sex, v in bodies_per_sex.items()}
    for m, k in enumerate(MEASUREMENT_NAMES):
        unit = "kg" if k == "weight" else "mm"
        lines.append(f"| {k} ({unit}) | {diff['female'][:, m].mean():+.1f} | {diff['male'][:, m].mean():+.1f} |")
    for r in results:
        lines += ["", f"## {r['sex'].capitalize()}: path by path", "",
                  "Columns: the release's value on its mean mesh; the registered body measured with the carried "
                  "definition (A on body A, B on body B); how far the control points moved to reach the Anny "
                  "surface (mean / largest, mm: the registration's gap along that path); the two definitions "
                  "measured on the same 60 Anny bodies (30 women, 30 men): mean |A - B| beside the population's "
                  "std.", "",
                  "| measurement | carried as | release, mean mesh | A on body A | B on body B | point gap (mm) | "
                  "mean abs(A - B) on Anny bodies | population std |", "|---|---|---|---|---|---|---|---|"]
        for row in r["rows"]:
            unit = "kg" if row["name"] == "weight" else "mm"
            lines.append(f"| {row['name']} ({unit}) | {row['how']} | {row['release']:.1f} | {row['a']:.1f} | "
                         f"{row['b']:.1f} | {row['gap']} | {row['spread']:.2f} | {row['scale']:.1f} |")
        loose = [row for row in r["rows"] if row["gap_max"] > GAP_MM]
        if loose:
            lines += ["", f"Paths with a control point more than {GAP_MM:.0f} mm from the registered surface "
                      "(carried to the closest point there all the same; the registration is loosest on the hands "
                      "and where the SPRING and Anny surfaces differ in shape): "
                      + ", ".join(f"`{row['name']}` ({row['gap_max']:.0f} mm)" for row in loose) + "."]
        lines += ["", "The three paths kept as Anny's own, beside the same paths carried point by point (mm): on "
                  "the registered body A (where the carried path reads the release's value, the registration being "
                  f"tight), then the mean over 30 Anny bodies of the sex (seed {OWN_SEED[r['sex']]}) beside the real "
                  f"table's mean ({r['sex']}s of `../shared/spring`), and the carried path's longest segment on "
                  "Anny's mean adult (no point lands on another part). On Anny's own bodies the carried sleeves and "
                  "wrist loop read 10 to 60 mm more than the real people's means, Anny's own paths within a few: "
                  "the registration lays Anny's hand onto the release's, but on Anny's bodies the hand and wrist "
                  "lie otherwise (fingers spread, thumb apart), so the same barycentric points run onto the hand.", "",
                  "| measurement | release, mean mesh | carried, on body A | Anny's own, on body A | carried, 30 "
                  "Anny bodies | Anny's own, 30 Anny bodies | real people's mean | longest carried segment (mm) |",
                  "|---|---|---|---|---|---|---|---|"]
        for k, rel, pa, oa, pown, oown, real, sg in r["native_rows"]:
            lines.append(f"| {k} | {rel:.1f} | {pa:.1f} | {oa:.1f} | {pown:.1f} | {oown:.1f} | {real:.1f} | {sg:.0f} |")
    return lines


def main():
    import trimesh

    from jaxbody.data import synth

    ap = argparse.ArgumentParser()
    ap.add_argument("--spring-dir", default=str(ROOT.parent / "shared" / "spring"))
    args = ap.parse_args()
    spring = Path(args.spring_dir)
    missing = [n for n in MEAN_OBJ.values() if not (spring / n).exists()]
    if missing:
        raise SystemExit(f"no SPRING mean {', '.join(missing)} at {spring}: pass --spring-dir")
    faces = synth.anny_faces()
    n_vertices = synth.anny_model().template_vertices.shape[0]
    labels = trimesh.graph.connected_component_labels(
        trimesh.Trimesh(synth.mean_body("female"), faces, process=False).face_adjacency, node_count=len(faces))
    main_faces = faces[labels == np.bincount(labels).argmax()]
    keep = height_and_weight(faces, main_faces, n_vertices)
    by_sex = {sex: synth.synthesize(sex, 30, seed=OWN_SEED[sex], progress=False).vertices for sex in OWN_SEED}
    bodies = np.concatenate([by_sex["female"], by_sex["male"]])
    results = [derive(sex, spring, faces, main_faces, keep, bodies, by_sex[sex]) for sex in ("female", "male")]
    lines = report(results, by_sex)
    (ROOT / "docs" / "definition_transfer.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
