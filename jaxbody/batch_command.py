"""The batch's command line (jaxbody.cli): ``fit-scan`` over many scans, ``reshape`` / ``impute --table``.

The options a batch adds to those commands, the checks made before Ray starts, the summary line and the exit code;
the batch itself is :mod:`jaxbody.batch`.
"""

from __future__ import annotations

import sys
from pathlib import Path

from jaxbody.batch import run_table, summary_line

__all__ = ["add_batch_options", "from_command_line", "table_command"]


def add_batch_options(parser) -> None:
    parser.add_argument("--out-dir", default=None, help="batch: one output per input here; a rerun skips what is there")
    parser.add_argument("--address", default=None, help="batch: an existing Ray cluster (default: a local Ray)")
    parser.add_argument("--workers", type=int, default=None, help="batch, local Ray: worker processes (default: cores)")


def from_command_line(args, run) -> int:
    """A batch command: the model checked first (before Ray starts), then ``run(model_path)``; one summary line,
    and exit 3 with the summary's path when any input failed."""
    from jaxbody.model.file import load_model, model_path

    if not args.out_dir:
        raise ValueError("a batch (a folder, a .txt list or a glob of scans; a --table of people) writes one output "
                         "per input: give --out-dir DIR")
    if args.workers is not None and not 1 <= args.workers <= 1024:
        raise ValueError(f"--workers must be from 1 to 1024, got {args.workers}")
    load_model(args.model, sex=args.sex)
    summary = run(str(args.model or model_path(args.sex)))
    print(summary_line(summary))
    if summary["failed"]:
        print(f"jaxbody {args.command}: {len(summary['failed'])} failed: see {Path(args.out_dir) / 'summary.json'}",
              file=sys.stderr)
        return 3
    return 0


def table_command(args) -> int | None:
    """``jaxbody reshape|impute``: None for one request given as values; the batch's exit code for --table."""
    if args.table is None:
        if not args.values:
            raise ValueError(f"give measurements (e.g. height=170cm weight=65kg) or --table; see jaxbody "
                             f"{args.command} -h")
        return None
    if args.values:
        raise ValueError("give measurements or --table, not both")
    from jaxbody.model.methods import DEFAULT_METHOD

    return from_command_line(args, lambda model: run_table(
        args.table, args.out_dir, args.model, kind=args.command, sex=args.sex,
        method=getattr(args, "method", DEFAULT_METHOD), exact=getattr(args, "exact", True),
        topology=getattr(args, "topology", "anny"), units=tuple(args.units or ()), address=args.address,
        workers=args.workers, pose=getattr(args, "pose", "a"), mesh_format=getattr(args, "mesh_format", "obj")))
