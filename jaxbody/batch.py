"""Batch jobs on Ray: a folder of scans fitted, a table of people reshaped or imputed, each an independent task.

``jaxbody fit-scan scans/ --out-dir fits/`` (a folder, a glob in quotes, or a ``.txt`` list of paths) and ``jaxbody
reshape|impute --table people.csv --out-dir out/`` run here. Ray (PyPI ``ray``, the ``batch`` extra) schedules the
tasks: a local Ray with one worker a core by default (from Python, a Ray the caller started is used and left running),
``--address`` for an existing cluster (``ray start --head`` on one node, ``ray start --address=HEAD:6379`` on the
others; every node needs jaxbody and the model file at one path). Every output is written atomically and named after
its input (the scan's file stem, the table row's ``id`` or ``row-<n>``), so a rerun skips what is already there; a
scan or row that fails is listed with its error in ``summary.json`` and the batch goes on. The summary also holds the
measured throughput.
"""

from __future__ import annotations

import csv
import glob
import io
import json
import logging
import sys
import time
import warnings
from pathlib import Path

from jaxbody.data.atomic import atomic_write_bytes
from jaxbody.measurements.names import MEASUREMENT_NAMES
from jaxbody.measurements.table import read_people_table
from jaxbody.online.table_check import check_table, refused_rows_message

__all__ = ["scan_inputs", "table_rows", "run_scans", "run_table", "summary_line", "SCAN_SUFFIXES", "ROWS_PER_TASK",
           "PEOPLE_TABLE"]

SCAN_SUFFIXES = (".ply", ".obj", ".stl", ".off", ".xyz")
ROWS_PER_TASK = 256  # people a task reshapes: Ray's per-task cost stays small beside theirs
PEOPLE_TABLE = "people.csv"  # a table batch's combined output: every row's measurements, warnings and mesh
_MODELS: dict = {}  # per worker process: model path -> ((sex, mtime, size), model), loaded once


def scan_inputs(spec: str) -> list[Path]:
    """The scans a spec names: a folder (its scan files), a ``.txt`` list of paths, or a glob pattern."""
    path = Path(spec)
    if path.is_dir():
        found = sorted(p for p in path.iterdir() if p.suffix.lower() in SCAN_SUFFIXES and p.is_file())
    elif path.suffix.lower() == ".txt" and path.is_file():
        lines = [ln.strip() for ln in path.read_text(errors="replace").splitlines()]
        found = [Path(ln) if Path(ln).is_absolute() else path.parent / ln for ln in lines if ln and ln[0] != "#"]
    elif any(c in spec for c in "*?["):
        found = sorted(Path(p) for p in glob.glob(spec, recursive=True) if Path(p).suffix.lower() in SCAN_SUFFIXES)
    else:
        raise ValueError(f"{spec} is not a folder, a .txt list of scans or a glob pattern")
    if not found:
        raise ValueError(f"{spec} names no scan files ({', '.join(SCAN_SUFFIXES)})")
    stems = [p.stem for p in found]
    twice = sorted({s for s in stems if stems.count(s) > 1})
    if twice:
        raise ValueError(f"scans share the names {twice[:5]}: their outputs would overwrite each other")
    return found


def table_rows(path: str | Path, *, units: tuple[str, ...] = ()) -> list[tuple[str, dict]]:
    """(id, {name: value in mm and kg}) of each row of a CSV or Parquet table of people; empty cells unknown.

    Columns as :func:`jaxbody.measurements.table.read_people_table` reads them (units in the names, aliases)."""
    table = read_people_table(path, units=units)
    return [(ident, {k: float(v) for k, v in zip(MEASUREMENT_NAMES, row) if v == v})
            for ident, row in zip(table.ids, table.rows)]


def _model(path: str, sex: str):
    # A worker of the caller's Ray outlives the batch: a model rewritten at the same path (jaxbody train) is read
    # again, not answered from the copy loaded before.
    from jaxbody.model.file import load_model

    stat = Path(path).stat()
    key = (sex, stat.st_mtime_ns, stat.st_size)
    if path not in _MODELS or _MODELS[path][0] != key:
        _MODELS[path] = (key, load_model(path, sex=sex))
    return _MODELS[path][1]


def _write_json(path: Path, value) -> None:
    atomic_write_bytes(path, (json.dumps(value, indent=1) + "\n").encode())


def _fit_one(scan: str, out_dir: str, model_path: str, sex: str, method: str, scale: float, *,
            compile_cache: bool = True) -> dict:
    """One scan: fitted, its measurements (JSON) and completed body (OBJ) written. Errors are returned."""
    from jaxbody.compilation_cache import enable
    from jaxbody.data.mesh_io import read_scan, save_mesh
    from jaxbody.inverse.fit import fit_scan

    if compile_cache:  # a worker compiles the fit once; the next batch's workers read it from disk
        enable()
    t0 = time.perf_counter()
    try:
        points, faces = read_scan(scan)
        fit = fit_scan(_model(model_path, sex), points * scale, method=method, faces=faces)
        stem = Path(scan).stem
        save_mesh(Path(out_dir) / f"{stem}.obj", fit.vertices, fit.faces)
        _write_json(Path(out_dir) / f"{stem}.json", {
            "scan": scan, "measurements": fit.measurements, "uncertainty": fit.uncertainty,
            "residual_mm": fit.residual_mm, "inlier_fraction": fit.inlier_fraction})
        return {"input": scan, "seconds": time.perf_counter() - t0}
    except Exception as e:  # noqa: BLE001 - one bad scan must not stop the batch: reported in the summary
        return {"input": scan, "error": f"{type(e).__name__}: {e}"}


def _people(rows: list, out_dir: str, model_path: str, sex: str, kind: str, method: str,
            exact: bool = True, topology: str = "anny", pose: str = "a", mesh_format: str = "obj", *,
            compile_cache: bool = True) -> list[dict]:
    """A block of table rows reshaped (a mesh + JSON each) or imputed (JSON each). Errors are returned per row."""
    from jaxbody.compilation_cache import enable
    from jaxbody.online.export import save_body
    from jaxbody.online.prepare import prepare

    if compile_cache:  # as for scans: the next batch's workers read the compiled reshape from disk
        enable()
    model, out, results = _model(model_path, sex), Path(out_dir), []
    for ident, values in rows:
        try:
            if kind == "reshape":
                body = model.reshape(values, method=method, exact=exact)
                save_body(out / f"{ident}.{mesh_format}", body.vertices, body.faces, pose=pose, topology=topology)
                record = {"id": ident, "given": values, "used": body.used, "measured": body.measured, "pose": pose,
                          "extended": body.extended, "warnings": body.warnings, "measured_in_pose": "a"}
            else:
                request = prepare(model, values)
                record = {"id": ident, "given": values, "warnings": list(request.warnings),
                          "imputed": dict(zip(MEASUREMENT_NAMES, request.rows[0].tolist()))}
            _write_json(out / f"{ident}.json", record)
            results.append({"input": ident})
        except Exception as e:  # noqa: BLE001 - one bad row must not stop the batch: reported in the summary
            results.append({"input": ident, "error": f"{type(e).__name__}: {e}"})
    return results


def _run(command: str, jobs: list, total: int, skipped: int, out_dir: Path, address, workers, progress,
         refused: list | None = None) -> dict:
    """Submit ``jobs`` ((function, args) pairs) to Ray, collect results as they finish, write the summary.

    refused: inputs turned away before Ray started ({"input", "error"}), reported among the failures."""
    refused = list(refused or ())
    import ray
    from tqdm import tqdm

    t0 = time.perf_counter()
    # A Ray the caller started (a notebook's, a cluster driver's) is used as it is and left running, its workers
    # warm; else one is started for this call, quiet (INFO lines would bury the summary), and shut down after.
    if ours := not ray.is_initialized():
        ray.init(address=address, num_cpus=None if address else workers, include_dashboard=False,
                 log_to_driver=False, logging_level=logging.WARNING)
    elif address is not None:
        raise ValueError(f"Ray already runs in this process: a batch on {address!r} needs ray.shutdown() first, "
                         "or leave the address out to use the running one")
    elif workers is not None:
        warnings.warn("Ray already runs in this process: its cluster is used, the workers given are ignored "
                      "(ray.shutdown() first to start one with them)", stacklevel=3)
    try:
        remote = {fn: ray.remote(num_cpus=1)(fn) for fn in {fn for fn, _ in jobs}}
        # The caller's workers keep the caller's JAX settings: jaxbody's compilation cache only in a Ray it started.
        refs = [remote[fn].remote(*args, compile_cache=ours) for fn, args in jobs]
        results = []
        with tqdm(total=total - skipped - len(refused), disable=not progress, unit="item", desc=command) as bar:
            while refs:
                done, refs = ray.wait(refs, num_returns=1)
                try:
                    got = ray.get(done[0])
                except Exception as e:  # noqa: BLE001 - a worker that died: its items are failures
                    got = {"input": "(a task whose worker died)", "error": f"{type(e).__name__}: {e}"}
                got = got if isinstance(got, list) else [got]
                results += got
                bar.update(len(got))
        cluster = ray.cluster_resources().get("CPU", 0)
    finally:
        if ours:
            ray.shutdown()
    seconds = time.perf_counter() - t0
    failed = refused + [r for r in results if "error" in r]
    item = [r["seconds"] for r in results if "seconds" in r]
    summary = {"command": command, "total": total, "skipped": skipped,
               "succeeded": len(results) + len(refused) - len(failed),
               "failed": failed, "seconds": round(seconds, 2), "cpus": cluster,
               "median_item_seconds": round(float(sorted(item)[len(item) // 2]), 2) if item else None,
               "per_hour": round(3600 * (len(results) + len(refused) - len(failed)) / seconds, 1) if seconds > 0
               else None}
    _write_json(out_dir / "summary.json", summary)
    return summary


def run_scans(spec: str, out_dir: str | Path, model_path: str | Path, *, sex: str, method: str = "rfe",
              address: str | None = None, workers: int | None = None, progress: bool = True,
              scale: float = 1.0) -> dict:
    """Fit every scan of ``spec`` (see :func:`scan_inputs`; coordinates times ``scale`` make metres) on Ray;
    returns the summary (also ``summary.json``)."""
    scans, out = scan_inputs(spec), Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    todo = [s for s in scans if not ((out / f"{s.stem}.json").exists() and (out / f"{s.stem}.obj").exists())]
    jobs = [(_fit_one, (str(s), str(out), str(model_path), sex, method, float(scale))) for s in todo]
    return _run("fit-scan", jobs, len(scans), len(scans) - len(todo), out, address, workers, progress)


def run_table(table: str | Path, out_dir: str | Path, model_path: str | Path | None, *, kind: str, sex: str,
              method: str = "local_all", exact: bool = True, topology: str = "anny", units: tuple[str, ...] = (),
              address: str | None = None, workers: int | None = None, progress: bool = True, pose: str = "a",
              mesh_format: str = "obj") -> dict:
    """Reshape or impute every row of a table on Ray (blocks of ROWS_PER_TASK); returns the summary.

    The table is read (:func:`jaxbody.measurements.table.read_people_table`: units in the column names or
    ``units``, aliases, a ``sex`` column) and every row checked against its model before Ray starts. A row's sex
    is its ``sex`` cell, else ``sex``; ``model_path`` is the model of one sex (None: each sex's default model).
    exact: reshaped bodies measure the row's given values (the default, as ``jaxbody reshape``); False for the
    paper's mode. topology, pose, mesh_format: how each body is written (:func:`jaxbody.online.export.save_body`;
    a ``glb`` on Anny's topology is rigged); the measurements are the training pose's whatever the pose.
    Besides one JSON (and OBJ) per row, writes PEOPLE_TABLE: every row's measurements, warnings, mesh file and
    error.
    """
    from jaxbody.data.mesh_io import MESH_FORMATS
    from jaxbody.data.output_topology import TOPOLOGIES
    from jaxbody.deformation.named_poses import POSES
    from jaxbody.model.file import load_model
    from jaxbody.model.file import model_path as default_path

    if kind not in ("reshape", "impute"):
        raise ValueError(f"kind must be 'reshape' or 'impute', got {kind!r}")
    if topology not in TOPOLOGIES or pose not in POSES or mesh_format not in MESH_FORMATS:
        raise ValueError(f"topology {topology!r}, pose {pose!r}, mesh format {mesh_format!r}: use a topology of "
                         f"{TOPOLOGIES}, a pose of {POSES} and a format of {MESH_FORMATS}")
    people, out = read_people_table(table, units=units), Path(out_dir)
    sexes = people.sexes or (sex,) * len(people.ids)
    paths = {s: str(model_path) if model_path is not None else str(default_path(s)) for s in sorted(set(sexes))}
    models = {s: load_model(p, sex=s) for s, p in paths.items()}
    for s, m in models.items():
        if m.sex != s:
            raise ValueError(f"{table}: rows of sex {s} need a {s} model; {paths[s]} is {m.sex}'s (leave --model "
                             "out to use each sex's default model)")
    # Every row checked before Ray starts: a table in the wrong unit is told so at once, not row by row from the
    # workers; the good rows of a table with a few bad ones still run.
    bad = check_table(people, models)
    if bad:
        message = refused_rows_message(people, bad, str(table))
        if len(bad) == len(people.ids):
            raise ValueError(message + "; nothing was run")
        print(f"warning: {message}", file=sys.stderr)
    rows = [(ident, s, {k: float(v) for k, v in zip(MEASUREMENT_NAMES, row) if v == v})
            for ident, s, row in zip(people.ids, sexes, people.rows)]
    out.mkdir(parents=True, exist_ok=True)
    todo = [r for i, r in enumerate(rows) if i not in bad and not (
        (out / f"{r[0]}.json").exists() and (kind == "impute" or (out / f"{r[0]}.{mesh_format}").exists()))]
    jobs = []
    for s in sorted(set(sexes)):
        mine = [(ident, values) for ident, row_sex, values in todo if row_sex == s]
        jobs += [(_people, (mine[i:i + ROWS_PER_TASK], str(out), paths[s], s, kind, method, bool(exact), topology,
                          pose, mesh_format))
                 for i in range(0, len(mine), ROWS_PER_TASK)]
    summary = _run(kind, jobs, len(rows), len(rows) - len(todo) - len(bad), out, address, workers, progress,
                   refused=[{"input": people.ids[i], "error": f"ValueError: {why}"} for i, why in bad.items()])
    _write_people_table(out, rows, kind, summary, mesh_format)
    return summary


def _write_people_table(out: Path, rows: list, kind: str, summary: dict, mesh_format: str = "obj") -> None:
    """PEOPLE_TABLE from the rows' JSON files: id, sex, mesh, the 19 values (a body's extended too), warnings, error."""
    from jaxbody.measurements.sheet import EXTENDED_NAMES

    failed = {f["input"]: f["error"] for f in summary["failed"]}
    key = "measured" if kind == "reshape" else "imputed"
    names = MEASUREMENT_NAMES + (EXTENDED_NAMES if kind == "reshape" else ())
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["id", "sex", "mesh", *(f"{k}_{'kg' if k == 'weight' else 'mm'}" for k in names), "warnings", "error"])
    for ident, s, _ in rows:
        record = {}
        if ident not in failed and (out / f"{ident}.json").exists():
            record = json.loads((out / f"{ident}.json").read_text())
        values = {**(record.get(key) or {}), **(record.get("extended") or {})}
        mesh = f"{ident}.{mesh_format}" if kind == "reshape" and record else ""
        w.writerow([ident, s, mesh, *(f"{values[k]:.2f}" if k in values else "" for k in names),
                    "; ".join(record.get("warnings") or ()), failed.get(ident, "")])
    atomic_write_bytes(out / PEOPLE_TABLE, buf.getvalue().encode())


def summary_line(summary: dict) -> str:
    """One line for the CLI."""
    return (f"{summary['command']}: {summary['succeeded']} done, {summary['skipped']} already there, "
            f"{len(summary['failed'])} failed of {summary['total']} in {summary['seconds']:.1f} s "
            f"({summary['per_hour'] or 0:.0f} an hour on {summary['cpus']:.0f} CPUs)")
