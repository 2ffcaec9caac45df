"""The ``jaxbody`` command line: synth, measure, train, impute, reshape, demo."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _cmd_synth(args) -> int:
    from jaxbody.synth import synthesize

    out = Path(args.output)
    if out.suffix != ".npz":
        raise ValueError(f"-o must name a .npz file, got {out}")
    ds = synthesize(args.sex, args.n, args.seed, progress=not args.quiet)
    ds.save(out)
    print(f"wrote {len(ds)} {args.sex} bodies to {out} (sha256 {ds.content_hash[:12]})")
    return 0


def _cmd_measure(args) -> int:
    import numpy as np

    from jaxbody.measure import as_dict, load_definition, measure
    from jaxbody.mesh_io import read_mesh

    vertices, faces = read_mesh(args.mesh)
    if not np.all(np.isfinite(vertices)):
        raise ValueError(f"{args.mesh} has NaN or infinite vertex coordinates")
    if args.definition == "anny":
        definition = load_definition("anny")
    else:
        from jaxbody.spring import read_control_points

        definition = read_control_points(args.definition, faces, vertices)
    values = as_dict(measure(definition, vertices, tape=args.tape))
    values = {k: round(v, 3) for k, v in values.items()}
    if args.json:
        print(json.dumps(values))
    else:
        for k, v in values.items():
            print(f"{k:30s} {v:10.1f} {'kg' if k == 'weight' else 'mm'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="jaxbody", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("synth", help="synthesize a population of Anny bodies to a .npz dataset")
    s.add_argument("--sex", choices=["female", "male"], required=True)
    s.add_argument("--n", type=int, default=1500)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("-o", "--output", required=True)
    s.add_argument("--quiet", action="store_true")
    s.set_defaults(func=_cmd_synth)

    m = sub.add_parser("measure", help="print the 19 measurements of a mesh (mm, kg)")
    m.add_argument("mesh")
    m.add_argument("--definition", default="anny", help="'anny' or a SPRING control-point file")
    m.add_argument("--tape", action="store_true", help="circumferences as a tape measure (convex hull)")
    m.add_argument("--json", action="store_true")
    m.set_defaults(func=_cmd_measure)

    for register in _EXTRA_COMMANDS:
        register(sub)
    return p


def _cmd_train(args) -> int:
    from jaxbody.train import train_from_config

    paths = train_from_config(args.config, args.out_dir, progress=not args.quiet, n_override=args.n)
    for p in paths:
        print(p)
    return 0


def _register_train(sub):
    t = sub.add_parser("train", help="train the models of a config (both sexes) and write model files")
    t.add_argument("--config", default="configs/default.toml")
    t.add_argument("--out-dir", default=None, help="folder for model-<sex>.npz (default: the cache, ~/.cache/jaxbody)")
    t.add_argument("--n", type=int, default=None, help="override the number of bodies per sex")
    t.add_argument("--quiet", action="store_true")
    t.set_defaults(func=_cmd_train)


_EXTRA_COMMANDS: list = [_register_train]


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError, ImportError) as e:
        print(f"jaxbody {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
