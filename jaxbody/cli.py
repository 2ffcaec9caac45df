"""The ``jaxbody`` command line: synth, measure, train, impute, reshape, demo, fit-scan, app.

Every expected failure (bad input, a missing or damaged file, a solve that did
not converge, a scan that cannot be fitted) ends as one line on stderr and a
non-zero exit: 2 for input and files, 3 for a solve or fit that failed. Output
paths are checked before any work is done.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from jaxbody.app.command import register as register_app
from jaxbody.batch_command import add_batch_options, table_command
from jaxbody.cli_help import CommandParser, HelpFormatter, measurement_list, version_line
from jaxbody.data.atomic import check_output_path as _check_output
from jaxbody.deformation.pose_names import POSES, TRAINING_POSE
from jaxbody.errors import ConvergenceError, FileFormatError, ScanError
from jaxbody.model.methods import DEFAULT_METHOD, METHODS

MESH_SUFFIXES = (".obj", ".ply", ".glb", ".stl", ".off")
MESH_BYTES = 2 * 2**20  # about what one written body takes (an OBJ of Anny's 13 718 vertices is 1 MB)
BODY_BYTES = 165_000  # one body's float32 vertices in a dataset
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}  # --scan-units


def _cmd_synth(args) -> int:
    from jaxbody.data.synth import MAX_BODIES, synthesize

    if not 1 <= args.n <= MAX_BODIES:
        raise ValueError(f"--n must be from 1 to {MAX_BODIES} bodies, got {args.n}")
    _check_output(args.output, (".npz",), size_hint=args.n * BODY_BYTES)
    out = Path(args.output)
    ds = synthesize(args.sex, args.n, args.seed, progress=not args.quiet)
    ds.save(out)
    print(f"wrote {len(ds)} {args.sex} bodies to {out} (sha256 {ds.content_hash[:12]})")
    return 0


def _cmd_measure(args) -> int:
    from jaxbody.data.faces import restore_vertex_order
    from jaxbody.data.mesh_io import load_mesh
    from jaxbody.data.topology import centred, check_body_mesh
    from jaxbody.measurements.loading import load_definition
    from jaxbody.measurements.measure import as_dict, measure
    from jaxbody.measurements.names import unit_of

    vertices, faces = load_mesh(args.mesh)
    definition = load_definition(args.definition, mesh=(vertices, faces), sex=args.sex)
    if len(vertices) != definition.n_vertices or Path(args.mesh).suffix.lower() == ".stl":
        vertices, faces = restore_vertex_order(vertices, faces, definition.topology)  # STL keeps no numbering
    check_body_mesh(vertices, faces, definition, source=args.mesh)
    vertices, _ = centred(vertices, source=args.mesh)  # scanner coordinates: moved in float64, measured in float32
    values = as_dict(measure(definition, vertices, tape=args.tape))
    if args.extended:
        import numpy as np

        from jaxbody.measurements.sheet import EXTENDED_NAMES, measure_extended

        if definition.topology != "anny":
            raise ValueError(f"--extended measures a body on Anny's topology; {args.mesh} is of "
                             f"{definition.topology!r}")
        values.update(zip(EXTENDED_NAMES, np.asarray(measure_extended(vertices)).tolist()))
    values = {k: round(v, 3) for k, v in values.items()}
    if args.json:
        print(json.dumps(values))
    else:
        for k, v in values.items():
            print(f"{k:30s} {v:10.1f} {unit_of(k)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="jaxbody", description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--version", action="version", version=version_line())
    sub = p.add_subparsers(dest="command", required=True, parser_class=CommandParser)

    s = sub.add_parser("synth", help="synthesize a population of Anny bodies to a .npz dataset")
    s.add_argument("--sex", choices=["female", "male"], required=True, help="the bodies' sex")
    s.add_argument("--n", type=int, default=1500, help="how many bodies")
    s.add_argument("--seed", type=int, default=0, help="the random draw's seed (the same seed, the same bodies)")
    s.add_argument("-o", "--output", required=True, help="the dataset file to write (.npz)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=_cmd_synth)

    m = sub.add_parser("measure", help="print the 19 measurements of a mesh (mm, kg)")
    m.add_argument("mesh", help="a body mesh (.obj, .ply, .stl, .off, .glb) in metres, of the definition's topology")
    m.add_argument("--definition", default="anny", help="'anny' or a SPRING control-point file")
    m.add_argument("--sex", choices=["female", "male"], default="female",
                   help="whose 'anny' definition: each sex's is carried from the release's mean mesh of that sex")
    m.add_argument("--tape", action="store_true", help="circumferences as a tape measure (convex hull)")
    m.add_argument("--extended", action="store_true",
                   help="also the extended sheet: 21 more measurements named after ISO 8559-1 (bust, underbust, "
                        "waist, hips, neck base, head, elbow, forearm, thigh, calf, ankle girths, heights, shoulder "
                        "width, arm and back lengths), on a body of Anny's topology standing Z up in the A-pose")
    m.add_argument("--json", action="store_true", help="print one JSON object (mm, kg) instead of a table")
    m.set_defaults(func=_cmd_measure)

    for register in _EXTRA_COMMANDS:
        register(sub)
    return p


def _cmd_train(args) -> int:
    from jaxbody.training.pipeline import train_from_config

    paths = train_from_config(args.config, args.out_dir, progress=not args.quiet, n_override=args.n)
    for p in paths:
        print(p)
    return 0


def _register_train(sub):
    t = sub.add_parser("train", help="train the models of a config (both sexes) and write model files")
    t.add_argument("--config", default="default",
                   help="a shipped config (default, quick, spring) or the path of a TOML config")
    t.add_argument("--out-dir", default=None, help="folder for model-<sex>.npz (default: the cache, ~/.cache/jaxbody)")
    t.add_argument("--n", type=int, default=None, help="override the number of bodies per sex")
    t.add_argument("--quiet", action="store_true", help="no progress bars")
    t.set_defaults(func=_cmd_train)


def _cmd_impute(args) -> int:
    if (rc := table_command(args)) is not None:
        return rc
    from jaxbody.measurements.names import MEASUREMENT_NAMES
    from jaxbody.measurements.units import parse_assignments
    from jaxbody.model.file import load_model
    from jaxbody.model.imputer import MAX_DRAWS
    from jaxbody.online.prepare import prepare

    if args.draws is not None and not 2 <= args.draws <= MAX_DRAWS:
        raise ValueError(f"--draws must be from 2 to {MAX_DRAWS} (Rubin's rules need at least 2), got {args.draws}")
    known = parse_assignments(args.values)
    model = load_model(args.model, sex=args.sex)
    request = prepare(model, known, draws=args.draws)
    _warn(request.warnings)
    est = dict(zip(MEASUREMENT_NAMES, request.rows[0].tolist()))
    out = {"given": known, "imputed": {k: round(v, 2) for k, v in est.items() if k not in known}}
    if request.spread is not None:
        out["spread"] = {k: round(float(v), 2) for k, v in zip(MEASUREMENT_NAMES, request.spread[0]) if k not in known}
    print(json.dumps(out) if args.json else "\n".join(f"{k:30s} {v:9.1f}" for k, v in est.items()))
    return 0


def _warn(warnings) -> None:
    print("".join(f"warning: {w}\n" for w in warnings), end="", file=sys.stderr)


def _cmd_reshape(args) -> int:
    from jaxbody.measurements.units import parse_assignments
    from jaxbody.model.file import load_model

    if (rc := table_command(args)) is not None:
        return rc
    known = parse_assignments(args.values)
    if args.pose != TRAINING_POSE and not args.output:
        raise ValueError(f"--pose {args.pose} poses the written body: give -o FILE (the measurements are the "
                         "training pose's either way)")
    if args.mesh_format != "obj":
        raise ValueError("--mesh-format is the format of a --table's meshes; one body's format is -o FILE's suffix")
    _check_output(args.output, MESH_SUFFIXES, size_hint=MESH_BYTES)
    model = load_model(args.model, sex=args.sex)
    body = model.reshape(known, method=args.method, exact=args.exact)
    _warn(body.warnings)
    if args.output:
        body.save(args.output, pose=args.pose, topology=args.topology)
    if args.json:
        print(json.dumps({"given": known, "used": body.used, "measured": body.measured, "topology": args.topology,
                          "pose": args.pose, "measured_in_pose": TRAINING_POSE}))
    elif args.output:
        posed = "" if args.pose == TRAINING_POSE else f" in pose {args.pose} (measured in the standing A-pose)"
        print(f"wrote {args.output}{posed}")
    return 0


def _cmd_demo(args) -> int:
    from jaxbody.evaluation.demo import run_demo

    run_demo(args.out_dir, args.config)
    return 0


def _register_online(sub):
    for name, func, text in (("impute", _cmd_impute, "fill in the missing measurements (MICE)"),
                             ("reshape", _cmd_reshape, "build a body from measurements")):
        c = sub.add_parser(name, help=text, epilog=measurement_list())
        c.add_argument("values", nargs="*", help="NAME=VALUE with units: height=170cm weight=65kg chest=36in")
        c.add_argument("--table", default=None,
                       help="batch on Ray: a CSV or Parquet table of people, one output per row and one combined "
                            "people.csv; columns id, sex and measurement names or aliases (waist, hip, inseam, "
                            "...), a unit in the name (height_cm, 'weight (lb)') or from --units")
        c.add_argument("--units", nargs="+", default=None, metavar="UNIT",
                       help="--table: the units of columns that name none, a length unit (mm, cm, m, in) and/or a "
                            "weight unit (kg, lb) (default: mm and kg)")
        add_batch_options(c)
        c.add_argument("--sex", choices=["female", "male"], default="female", help="the person's sex (which model)")
        c.add_argument("--model", default=None, help="model file (default: the trained model in the cache, else "
                                                     "the one shipped for --sex)")
        c.add_argument("--json", action="store_true", help="print one JSON object (mm, kg) instead of a table")
        c.set_defaults(func=func)
        if name == "impute":
            c.add_argument("--draws", type=int, default=None,
                           help="stochastic imputations for a spread (at least 2; default: none, no spread)")
        else:
            c.add_argument("--method", choices=list(METHODS), default=DEFAULT_METHOD,
                           help="the body map: local_all (ours, no selection), rfe (the paper's), spring (16 body "
                                "parts), global and global_raw (one PCA of the whole body)")
            c.add_argument("--exact", action=argparse.BooleanOptionalAction, default=True,
                           help="the body measures the given values (0.5 mm, 0.05 kg): the default; --no-exact is "
                                "the paper's mode, the method's body as its maps give it")
            c.add_argument("-o", "--output", default=None,
                           help="write the body: .obj, .ply, .stl, .off (metres, Z up) or .glb (Y up as glTF "
                                "viewers expect, normals, a material, rigged with Anny's skeleton; not rigged "
                                "with --topology spring); the format from the suffix")
            c.add_argument("--pose", choices=list(POSES), default=TRAINING_POSE,
                           help="the written body's pose: a (the training A-pose, the default), t, relaxed (arms "
                                "down) or sitting; the measurements are always the standing A-pose's")
            c.add_argument("--mesh-format", choices=[x[1:] for x in MESH_SUFFIXES], default="obj",
                           help="--table: the meshes' format (default obj; glb is rigged)")
            c.add_argument("--topology", choices=["anny", "spring"], default="anny",
                           help="the written meshes' topology: anny (13718 vertices) or spring (the SPRING "
                                "release's 12500, for its tools); the measurements are the Anny body's")
    d = sub.add_parser("demo", help="train the default model if needed, write example bodies and a contact sheet")
    d.add_argument("--out-dir", default="demo_output", help="the folder for the bodies and the contact sheet")
    d.add_argument("--config", default="default",
                   help="the config trained when the cache has no model: a shipped name (default, quick) or a path")
    d.set_defaults(func=_cmd_demo)


def _cmd_fit_scan(args) -> int:
    import numpy as np

    from jaxbody.data.mesh_io import read_scan
    from jaxbody.inverse.fit import fit_scan
    from jaxbody.model.file import load_model
    from jaxbody.online.export import save_body

    if Path(args.scan).is_dir() or Path(args.scan).suffix.lower() == ".txt" or any(c in args.scan for c in "*?["):
        from jaxbody.batch import run_scans
        from jaxbody.batch_command import from_command_line

        return from_command_line(args, lambda model: run_scans(
            args.scan, args.out_dir, model, sex=args.sex, method=args.method, address=args.address,
            workers=args.workers, scale=UNITS[args.scan_units]))
    _check_output(args.output, MESH_SUFFIXES, size_hint=MESH_BYTES)
    points, faces = read_scan(args.scan)
    model = load_model(args.model, sex=args.sex)
    fit = fit_scan(model, points * UNITS[args.scan_units], method=args.method, conform_surface=not args.no_conform,
                   clean=not args.keep_clutter, on_scan=args.on_scan, faces=faces)
    if args.output:
        save_body(args.output, fit.vertices, fit.faces)  # a .glb rigged, as reshape's
    out = {name: {k: round(v, 2) for k, v in getattr(fit, name).items()}
           for name in ("measurements", "uncertainty", "model_measurements", "shown")}
    out.update({"residual_mm": round(fit.residual_mm, 3), "inlier_fraction": round(fit.inlier_fraction, 3),
                "rotation": np.round(fit.rotation, 6).tolist(), "translation_m": np.round(fit.translation, 6).tolist(),
                **{f"{k}_rotation_rad": np.round(getattr(fit, f"{k}_rotation"), 4).tolist() for k in ("arm", "leg")},
                "joint_rotations_rad": {k: np.round(r, 4).tolist() for k, r in fit.joint_rotations.items()},
                "clutter_points_removed": fit.clutter.on_planes + fit.clutter.detached, "seen_share": fit.seen_share,
                "checks": {k: float(getattr(fit, k)) if np.isfinite(getattr(fit, k)) else None  # JSON has no inf
                           for k in ("placement_margin", "spread_left", "gap_share", "body_distance")}})
    print(json.dumps(out) if args.json else "\n".join(
        [f"{k:30s} {v:9.1f} +- {fit.uncertainty[k]:.1f}" for k, v in fit.measurements.items()]
        + [f"residual {fit.residual_mm:.2f} mm"]))
    return 0


def _register_inverse(sub):
    f = sub.add_parser("fit-scan", help="measurements and a complete body from a scan or partial mesh")
    f.add_argument("scan", help="a .ply, .obj, .stl, .off or .xyz file (any topology, points in metres); a folder, "
                                "a .txt list or a quoted glob of them runs as a batch on Ray (--out-dir)")
    f.add_argument("--sex", choices=["female", "male"], default="female", help="the person's sex (which model)")
    f.add_argument("--model", default=None, help="model file (default: the trained model in the cache, else the "
                                                 "one shipped for --sex)")
    f.add_argument("--method", choices=list(METHODS), default="rfe",
                   help="the body map fitted (rfe: the one the fit's uncertainty is calibrated for, "
                        "jaxbody/inverse/calibration.npz)")
    f.add_argument("--scan-units", choices=["m", "cm", "mm"], default="m", help="units of the scan's coordinates")
    f.add_argument("--no-conform", action="store_true",
                   help="measure the fitted model body as it is, without conforming it to the scan surface")
    f.add_argument("--keep-clutter", action="store_true", help="fit every point: remove no floor, wall or "
                                                               "detached thing first (the scan is the person alone)")
    f.add_argument("--on-scan", action="store_true", help="take each measurement on the scan where it shows the "
                                                          "path (jaxbody.inverse.on_scan), not on the fitted body")
    f.add_argument("--json", action="store_true", help="print one JSON object (mm, kg) instead of a table")
    f.add_argument("-o", "--output", default=None, help="write the completed body (.obj, .ply, .glb, .stl, .off)")
    add_batch_options(f)
    f.set_defaults(func=_cmd_fit_scan)


_EXTRA_COMMANDS: list = [_register_train, _register_online, _register_inverse, register_app]


def main(argv: list[str] | None = None) -> int:
    from jaxbody.compilation_cache import enable

    args = build_parser().parse_args(argv)
    enable()
    # Only the documented failures become one line on stderr (jaxbody.errors): a solve or fit that fell short
    # (3); bad input, a damaged or missing file, an optional extra not installed (2). Anything else is a bug and
    # keeps its traceback.
    try:
        return args.func(args)
    except BrokenPipeError:  # `jaxbody ... | head`: the reader went away; nothing left to say or flush
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except (ConvergenceError, ScanError) as e:
        print(f"jaxbody {args.command}: error: {e}", file=sys.stderr)
        return 3
    except (FileFormatError, ValueError, OSError, ImportError) as e:  # OSError: missing files, permissions, disks
        print(f"jaxbody {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
