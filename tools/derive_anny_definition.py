"""Derive the Anny-topology measurement definition from the SPRING release's (writes ``anny.npz``).

    python tools/derive_anny_definition.py [--spring-dir ../shared/spring]

The 19 measurements mean what the release's control points
(``body_control_points.txt``, MIT, Copyright (c) 2019 Yanhong Zeng) mean: they
are carried onto Anny by correspondence, not re-invented.

1. Registration: the release's mean female mesh (SPRING topology) is sampled
   as 30000 surface points and fitted by ``fit_scan`` with the trained default
   female model (Anny topology; arms turned about the shoulders, then the body
   conformed onto the points). Needs ``jaxbody train`` to have run, and the
   result depends on that model: the shipped definition was registered with
   the model of the synthetic distribution and the previous (Anny-native)
   definition; rerun with today's calibrated default, the registration
   changes by a few millimetres (chest 980 instead of 985 mm on body A), and
   the shipped real-people fit (``tools/derive_real_people.py``), the
   default model and the docs must then be regenerated with it.
2. Each control point of each path (its position on the mean mesh) goes to its
   closest point on the registered Anny body's surface, stored as barycentric
   weights of that Anny triangle (``jaxbody.measurements.transfer``). Loop
   planes (the tape variant) are taken on the average Anny woman in A-pose.
3. Three paths are not carried: the wrist loop and the two sleeve lengths.
   The registration is loosest on the arms and hands: the fit cannot bend
   wrists or fingers, the SPRING hand lies tens of millimetres off Anny's,
   and Anny's arms cannot take the mean mesh's length; carried, the sleeve
   paths end on Anny's fingers and the wrist loop runs onto the base of the
   thumb (the first runs of this script, written up in
   docs/definition_transfer.md). They stay Anny's own paths, placed by the
   same guide the release follows (``tools/anny_native_paths.py``: cervicale
   over the shoulder point and down the outside of the arm to the wrist; the
   loop perpendicular to the forearm at the wrist joint).
4. Height and weight keep their meaning on Anny: standing height (the mesh's
   z-extent) and enclosed volume (eyes and tongue excluded) x 1026 kg/m^3.

A second, independent registration (other surface samples, another placement,
another of the model's bodies) gives a second definition; both are measured on
the registered bodies and on Anny bodies of both sexes, to show how stable the
transfer is. Writes ``jaxbody/measurements/anny.npz``,
``tests/data/spring_mean_on_anny.npz`` (the registered body, for the tests) and
``docs/definition_transfer.md``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
NATIVE = ("wrist", "neck_shoulder_elbow_wrist", "shoulder_to_midhand")  # not carried: see the module docstring
GAP_MM = 10.0  # a control point that moved farther than this to reach Anny lies where the registration is loose


def registration(model, spring_v, spring_f, *, seed, angle, shift, method):
    """The SPRING mean female fitted on the Anny topology, in the SPRING mesh's frame."""
    import trimesh

    from jaxbody.inverse.fit import fit_scan

    pts = trimesh.sample.sample_surface(trimesh.Trimesh(spring_v, spring_f, process=False), 30000, seed=seed)[0]
    r = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    t0 = time.perf_counter()
    fit = fit_scan(model, pts @ r.T + shift, method=method, seed=seed)
    return (fit.vertices - shift) @ r, fit, time.perf_counter() - t0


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


def native_paths(names):
    """Anny's own paths of these measurements (tools/anny_native_paths.py): {index: (corners, weights)}."""
    import anny_native_paths

    from jaxbody.measurements import MEASUREMENT_NAMES

    v, bones, labels, faces, main_faces = anny_native_paths.anny_reference()
    own = anny_native_paths.derive(v, faces, bones, labels, main_faces)
    pm = np.asarray(own.point_measurement)
    out = {}
    for k in names:
        on = pm == MEASUREMENT_NAMES.index(k)
        out[MEASUREMENT_NAMES.index(k)] = (np.asarray(own.point_vertices)[on], np.asarray(own.point_weights)[on])
    return out


def main():
    import trimesh

    from jaxbody.data import synth
    from jaxbody.data.mesh_io import read_obj
    from jaxbody.measurements import MEASUREMENT_NAMES, load_definition, measure, measure_batch
    from jaxbody.measurements.definition import save_definition
    from jaxbody.measurements.measure import path_points
    from jaxbody.measurements.transfer import carry_definition
    from jaxbody.model.file import load_model

    ap = argparse.ArgumentParser()
    ap.add_argument("--spring-dir", default=str(ROOT.parent / "shared" / "spring"))
    args = ap.parse_args()
    spring = Path(args.spring_dir)
    if not (spring / "female_mean.obj").exists():
        raise SystemExit(f"no SPRING mean female at {spring}: pass --spring-dir")
    sv, sf = read_obj(spring / "female_mean.obj")
    sv = np.asarray(sv, np.float64)
    release = load_definition(spring / "body_control_points.txt", mesh=(sv, sf))
    release_values = np.asarray(measure(release, sv.astype(np.float32)), np.float64)

    model = load_model(sex="female")
    faces = synth.anny_faces()
    n_vertices = synth.anny_model().template_vertices.shape[0]
    labels = trimesh.graph.connected_component_labels(
        trimesh.Trimesh(synth.mean_body("female"), faces, process=False).face_adjacency, node_count=len(faces))
    main_faces = faces[labels == np.bincount(labels).argmax()]
    keep = height_and_weight(faces, main_faces, n_vertices)
    reference = synth.mean_body("female")
    native = native_paths(NATIVE)
    runs = {}
    for name, kw in (("A", dict(seed=0, angle=0.8, shift=np.array([0.4, -0.3, 0.1]), method="rfe")),
                     ("B", dict(seed=5, angle=-2.2, shift=np.array([-0.2, 0.5, 0.0]), method="local_all"))):
        body, fit, seconds = registration(model, sv, sf, **kw)
        definition, report = carry_definition(release, sv, sf, body, main_faces, keep, reference_vertices=reference,
                                             native=native)
        runs[name] = dict(body=body, fit=fit, seconds=seconds, definition=definition, report=report, kw=kw)
        print(f"registration {name}: residual {fit.residual_mm:.2f} mm, {seconds:.0f} s")

    a, b = runs["A"], runs["B"]
    # The evidence for keeping Anny's own paths: the same paths carried point by point.
    plain, _ = carry_definition(release, sv, sf, a["body"], main_faces, keep, reference_vertices=reference)
    plain_reg = np.asarray(measure(plain, a["body"].astype(np.float32)))
    plain_ref = np.asarray(measure(plain, reference.astype(np.float32)))
    native_ref = np.asarray(measure(a["definition"], reference.astype(np.float32)))
    seg = np.linalg.norm(np.diff(np.asarray(path_points(plain, reference.astype(np.float32))), axis=0), axis=1)
    seg_of = np.asarray(plain.point_measurement)[:-1]
    out = save_definition(a["definition"], ROOT / "jaxbody" / "measurements" / "anny.npz", meta=dict(
        derived_by="tools/derive_anny_definition.py",
        reference="SPRING release control points (MIT, (c) 2019 Yanhong Zeng) carried onto Anny by registration "
                  "to the release's mean female mesh"))
    (ROOT / "tests" / "data").mkdir(parents=True, exist_ok=True)
    np.savez_compressed(ROOT / "tests" / "data" / "spring_mean_on_anny.npz",
                        vertices=a["body"].astype(np.float32), release_values=release_values.astype(np.float32),
                        attribution=np.array("Anny body registered to the mean female mesh of the SPRING release "
                                             "of Zeng, Fu and Chao (MIT, (c) 2019 Yanhong Zeng)"))

    # Stability: both definitions on Anny bodies of both sexes (population sample, seeds apart from training).
    bodies = np.concatenate([synth.synthesize("female", 30, seed=901, progress=False).vertices,
                             synth.synthesize("male", 30, seed=902, progress=False).vertices])
    on_a = np.asarray(measure_batch(a["definition"], bodies))
    on_b = np.asarray(measure_batch(b["definition"], bodies))
    spread = np.abs(on_a - on_b).mean(0)
    scale = on_a.std(0)

    rows = []
    for m, k in enumerate(MEASUREMENT_NAMES):
        va = float(measure(a["definition"], a["body"].astype(np.float32))[m])
        vb = float(measure(b["definition"], b["body"].astype(np.float32))[m])
        rep = a["report"].get(m)
        ga = rep["gap"] * 1000 if rep else np.zeros(0)
        gap_txt = f"{ga.mean():.1f} / {ga.max():.1f}" if len(ga) else "-"
        how = rep["how"] if rep else "kept (Anny's own)"
        rows.append((k, release_values[m], va, vb, gap_txt, spread[m], scale[m], ga.max() if len(ga) else 0.0, how))

    unit = {"weight": "kg"}
    lines = ["# The release's measurement definitions on Anny", "",
             "Generated by `python tools/derive_anny_definition.py`. The SPRING release's mean female "
             f"({len(sv)} vertices, `../shared/spring/female_mean.obj`) was registered on the Anny topology twice, "
             "independently: A (30000 surface points, seed 0, turned 0.8 rad, the RFE body, "
             f"{a['seconds']:.0f} s, residual {a['fit'].residual_mm:.2f} mm) and B (other points, seed 5, turned "
             f"-2.2 rad, the all-measurement body, {b['seconds']:.0f} s, residual {b['fit'].residual_mm:.2f} mm); "
             "each fit turns the arms about the shoulders and conforms the body onto the points. Every control "
             "point of `body_control_points.txt` then goes to its closest point on the registered Anny surface "
             "(barycentric weights on that triangle, facing the way the release's surface faces there). The wrist "
             "loop and the two sleeve lengths are not carried but kept as Anny's own paths "
             "(`tools/anny_native_paths.py`; why: the last table). Definition A is the one shipped "
             "(`jaxbody/measurements/anny.npz`). Height is Anny's standing height (z-extent) and weight its "
             "enclosed volume x 1026 kg/m^3, as in the release.", "",
             "Columns: the release's value on its mean mesh; the registered body measured with the carried "
             "definition (A on body A, B on body B); how far the control points moved to reach the Anny surface "
             "(mean / largest, mm: the registration's gap along that path); and the two definitions measured on "
             "the same 60 Anny bodies (30 women, 30 men): mean |A - B| beside the population's std.", "",
             "| measurement | carried as | release, mean mesh | A on body A | B on body B | point gap (mm) | "
             "mean abs(A - B) on Anny bodies | population std |", "|---|---|---|---|---|---|---|---|"]
    for k, rel, va, vb, gap_txt, sp, sc, _, how in rows:
        u = unit.get(k, "mm")
        lines.append(f"| {k} ({u}) | {how} | {rel:.1f} | {va:.1f} | {vb:.1f} | {gap_txt} | {sp:.2f} | {sc:.1f} |")
    loose = [r for r in rows if r[7] > GAP_MM]
    diffs = np.array([abs(r[2] - r[1]) for r in rows[1:]])  # lengths (weight is row 0)
    lines += ["", f"On the registered body the carried lengths are within {diffs.max():.1f} mm of the release's "
              f"(mean {diffs.mean():.1f} mm); between the two registrations the definitions differ on Anny bodies by "
              f"at most {max(r[5] for r in rows[1:]):.1f} mm on average for a length."]
    if loose:
        lines += ["", "Paths with a control point more than "
                  f"{GAP_MM:.0f} mm from the registered surface (carried to the closest point there all the same; "
                  "the registration is loosest on the hands and where the SPRING and Anny surfaces differ in "
                  "shape): " + ", ".join(f"`{r[0]}` ({r[7]:.0f} mm)" for r in loose) + "."]
    lines += ["", "The three paths kept as Anny's own, beside the same paths carried point by point (mm): on the "
              "registered body A, then on the average Anny woman in A-pose, with the longest single segment of the "
              "carried path there (neighbouring control points are 1 to 5 mm apart on the release's mesh, so a "
              "segment of centimetres is a point that landed on another part: a finger, the thumb).", "",
              "| measurement | release, mean mesh | carried, on body A | Anny's own, on body A | carried, average "
              "woman | Anny's own, average woman | longest carried segment there |", "|---|---|---|---|---|---|---|"]
    for k in NATIVE:
        m = MEASUREMENT_NAMES.index(k)
        own_a = float(measure(a["definition"], a["body"].astype(np.float32))[m])
        lines.append(f"| {k} | {release_values[m]:.1f} | {plain_reg[m]:.1f} | {own_a:.1f} | {plain_ref[m]:.1f} | "
                     f"{native_ref[m]:.1f} | {1000 * seg[seg_of == m].max():.0f} |")
    (ROOT / "docs" / "definition_transfer.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(out)


if __name__ == "__main__":
    main()
