"""The bad-input probe: what a careless or hostile user tries, and how jaxbody answers; writes docs/reliability.md.

    python benchmarks/bad_input_probe.py [--quick]

Runs every case of five categories (CLI values and paths, mesh inputs, model
and dataset files, the Python API, the web app) and sorts each answer:

- clean refusal: a documented error (ValueError and its kinds FileFormatError
  and ScanError, TypeError, OSError, ConvergenceError; at the CLI, a non-zero
  exit with one line on stderr) whose message holds the case's hint;
- unclear message: refused so, but without the hint;
- traceback: any other exception (KeyError, IndexError, ...), or an exception
  escaping the CLI;
- accepted and wrong: a case that should be refused was answered, or a good
  case was answered wrongly or refused;
- hang: no answer within the case's time limit;
- correct: a good case (an STL a body was written as, a symlinked output,
  a typical request) answered right.

Also runs the app's load test: 20 sessions on loopback, each dragging sliders
for 30 s through viser's WebSocket protocol (:mod:`jaxbody.app.remote`),
latency percentiles per answer, and whether any session ever saw another's
value. Uses the cached default models (``jaxbody train``); ``--quick`` trains
the small ``quick`` config instead, into a temporary folder.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import re
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
_LOCKED_HEIGHT = re.compile(r"\| Height \(cm\) \| ([0-9.]+) \(locked\)")
DOCUMENTED = (ValueError, TypeError, OSError)  # ValueError covers FileFormatError and ScanError
CATEGORIES = ("CLI values, paths", "mesh inputs (measure, fit-scan)", "model and dataset files", "Python API",
              "web app")
OUTCOMES = ("clean refusal", "unclear message", "traceback", "accepted and wrong", "hang", "correct")


class Probe:
    def __init__(self):
        self.rows = []

    def _finish(self, category, name, outcome, detail):
        self.rows.append(dict(category=category, case=name, outcome=outcome, detail=detail[:200]))
        print(f"[{outcome:18s}] {category}: {name}: {detail[:120]}", flush=True)

    def _timed(self, fn, limit):
        box = {}

        def target():
            try:
                box["value"] = fn()
            except BaseException as e:  # noqa: BLE001 - the probe sorts every kind
                box["error"] = e

        t = threading.Thread(target=target, daemon=True)
        t.start()
        t.join(limit)
        return None if t.is_alive() else box

    def api(self, category, name, fn, hint=None, check=None, limit=300.0):
        """A Python call: refused with ``hint`` in the message, or (``check`` given) answered as check says."""
        box = self._timed(fn, limit)
        if box is None:
            return self._finish(category, name, "hang", f"no answer in {limit:.0f} s")
        if "error" in box:
            e = box["error"]
            text = f"{type(e).__name__}: {e}"
            if check is not None:
                return self._finish(category, name, "accepted and wrong", "a good case was refused: " + text)
            if not isinstance(e, DOCUMENTED):
                return self._finish(category, name, "traceback", text)
            return self._finish(category, name, "clean refusal" if hint is None or hint in str(e) else
                                "unclear message", text)
        if check is None:
            return self._finish(category, name, "accepted and wrong", f"answered: {str(box.get('value'))[:150]}")
        ok, what = check(box.get("value"))
        return self._finish(category, name, "correct" if ok else "accepted and wrong", what)

    def cli(self, category, name, argv, hint=None, check=None, limit=300.0):
        """A command line: refused (non-zero exit, one stderr line holding ``hint``), or answered per check."""
        from jaxbody.cli import main

        def run():
            out, err = io.StringIO(), io.StringIO()
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                try:
                    rc = main([str(a) for a in argv])
                except SystemExit as e:  # argparse: usage and one error line
                    rc = e.code
            return rc, out.getvalue(), err.getvalue()

        box = self._timed(run, limit)
        if box is None:
            return self._finish(category, name, "hang", f"no answer in {limit:.0f} s")
        if "error" in box:
            e = box["error"]
            return self._finish(category, name, "traceback", f"{type(e).__name__}: {e}")
        rc, out, err = box["value"]
        lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("usage:") and not
                 ln.startswith(" ") and not ln.startswith("warning:")]
        if check is not None:
            ok, what = check(rc, out, err)
            return self._finish(category, name, "correct" if ok else "accepted and wrong", what)
        if rc == 0:
            return self._finish(category, name, "accepted and wrong", f"rc 0: {out[:150]}")
        if "Traceback" in err or len(lines) != 1:
            return self._finish(category, name, "traceback", err[-200:])
        return self._finish(category, name, "clean refusal" if hint is None or hint in err else "unclear message",
                            lines[0])


def _models(quick: bool):
    from jaxbody.model.file import default_model_path, load_model

    if quick or not (default_model_path("female").exists() and default_model_path("male").exists()):
        from jaxbody.training.pipeline import train_from_config

        out = Path(tempfile.mkdtemp())
        train_from_config("quick", out, progress=False, log=lambda *a: None)
        return out / "model-female.npz", out / "model-male.npz"
    for sex in ("female", "male"):
        load_model(sex=sex)
    return default_model_path("female"), default_model_path("male")


def _rewrite(src, dst, edit, checksum=True):
    from jaxbody.data.container import digest

    with np.load(src) as z:
        header = json.loads(str(z["header"]))
        arrays = {k: z[k] for k in z.files if k != "header"}
    edit(header, arrays)
    if checksum and isinstance(header, dict):
        header["sha256"] = digest(arrays, header)
    buf = io.BytesIO()
    np.savez(buf, header=np.array(json.dumps(header)), **arrays)
    Path(dst).write_bytes(buf.getvalue())
    return dst


def probe_cli(p, model_path, work):
    C = CATEGORIES[0]
    m = ["--model", model_path]
    for values, hint in ((["weight=-10kg", "height=165cm"], "positive"), (["weight=0kg", "height=165cm"], "positive"),
                         (["chest=30cm"], "plausible range"), (["height=165cm", "weight=60lb"], "body mass index"),
                         (["weight=60"], "no unit"), (["height=1.6.5cm"], "not a number"),
                         (["height=abc"], "cannot read"),
                         (["height="], "cannot read"), (["=5cm"], "cannot read"), (["heigth=165cm"], "unknown"),
                         (["height=165furlong"], "not a length unit"), (["weight=65cm"], "not a weight unit"),
                         (["height=165cm", "height=170cm"], "twice"), (["height=nancm"], "not a number"),
                         (["height=infcm"], "not a number"), (["height=1e400cm"], "not a number"),
                         (["height=1e12mm"], "plausible range"), (["height=16.5cm"], "plausible range"),
                         (["height=165cm", "chest=300cm"], "plausible range"), (["weight=1000kg"], "plausible range")):
        p.cli(C, "reshape " + " ".join(values), ["reshape", *values, *m, "--json"], hint)
    p.cli(C, "reshape --method foo", ["reshape", "height=165cm", *m, "--method", "foo"], "invalid choice")
    p.cli(C, "reshape --sex x", ["reshape", "height=165cm", "--sex", "x"], "invalid choice")
    (work / "afile").write_text("x")
    for target, hint in ((work / "afile" / "x.obj", "is a file"), (work, "must end in"),
                         (work / "b.txt", "must end in"),
                         (Path("/proc/x.obj"), "cannot write")):
        p.cli(C, f"reshape -o {target.name or target}", ["reshape", "height=165cm", *m, "-o", target], hint)
    target = work / "target.obj"
    target.write_text("old")
    (work / "link.obj").symlink_to(target)
    p.cli(C, "reshape -o onto a symlink (written through)", ["reshape", "height=165cm", *m, "-o", work / "link.obj"],
          check=lambda rc, out, err: (rc == 0 and (work / "link.obj").is_symlink() and
                                      "\nv " in target.read_text(), f"rc {rc}, link kept, target written"))
    p.cli(C, "reshape -o into new folders", ["reshape", "height=165cm", *m, "-o", work / "new" / "deep" / "b.ply"],
          check=lambda rc, out, err: (rc == 0 and (work / "new" / "deep" / "b.ply").stat().st_size > 0, f"rc {rc}"))
    for n, hint in (("100000000", "--n must be"), ("0", "--n must be"), ("-5", "--n must be")):
        p.cli(C, f"synth --n {n}", ["synth", "--sex", "female", "--n", n, "-o", work / "x.npz"], hint)
    p.cli(C, "synth -o x.txt", ["synth", "--sex", "female", "--n", "2", "-o", work / "x.txt"], "must end in")
    p.cli(C, "synth -o under a file", ["synth", "--sex", "female", "--n", "2", "-o", work / "afile" / "x.npz"],
          "is a file")
    for d in ("1000000000", "0", "1", "-3"):
        p.cli(C, f"impute --draws {d}", ["impute", "height=165cm", *m, "--draws", d], "--draws must be")
    p.cli(C, "impute a typical request", ["impute", "height=165cm", "weight=60kg", *m, "--json"],
          check=lambda rc, out, err: (rc == 0 and 40 < json.loads(out)["imputed"]["chest"] / 10 < 130, out[:80]))
    p.cli(C, "train --config missing", ["train", "--config", work / "none.toml", "--out-dir", work], "config")
    (work / "bad.toml").write_text("[train\nn = ")
    p.cli(C, "train --config broken TOML", ["train", "--config", work / "bad.toml", "--out-dir", work], "TOML")
    p.cli(C, "train --n -1", ["train", "--config", "quick", "--n", "-1", "--out-dir", work], "n")
    p.cli(C, "measure a missing file", ["measure", work / "none.obj"], "no mesh file")
    p.cli(C, "measure a folder", ["measure", work], "folder")
    p.cli(C, "measure --definition missing", ["measure", work / "afile", "--definition", work / "none.txt"], "")
    p.cli(C, "fit-scan a missing file", ["fit-scan", work / "none.ply", *m], "no scan file")
    p.cli(C, "fit-scan a folder", ["fit-scan", work, *m], "folder")
    p.cli(C, "fit-scan --scan-units furlong", ["fit-scan", work / "none.ply", "--scan-units", "furlong"],
          "invalid choice")
    for port, hint in (("99999", "--port must be"), ("-1", "--port must be"), ("0", "--port must be")):
        p.cli(C, f"app --port {port}", ["app", *m, "--port", port], hint, limit=60)
    p.cli(C, "app --host not_a_host", ["app", *m, "--host", "not_a_host"], "--host", limit=60)
    p.cli(C, "app --host 10.255.255.1", ["app", *m, "--host", "10.255.255.1"], "cannot listen", limit=60)
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        p.cli(C, "app on a busy port", ["app", *m, "--port", busy.getsockname()[1]], "in use", limit=60)


def probe_meshes(p, model, model_path, work):
    import trimesh

    from jaxbody.data.mesh_io import write_mesh

    C = CATEGORIES[1]
    body = model.reshape({"height": 1650.0, "weight": 60.0})
    v, f = np.asarray(body.vertices, np.float64), np.asarray(body.faces)
    perm = np.random.default_rng(0).permutation(len(v))

    def measured_as_body(rc, out, err):
        if rc != 0:
            return False, err.strip()[:150]
        got = json.loads(out)
        worst = max(abs(got[k] - body.measured[k]) for k in got)
        return worst < 0.05, f"largest difference from the body's own values {worst:.3f}"

    for name, (verts, faces) in {"ok.obj": (v, f), "ok.stl": (v, f), "ok.ply": (v, f), "ok.off": (v, f),
                                 "ok.glb": (v, f)}.items():
        write_mesh(work / name, verts, faces)
        p.cli(C, f"measure a body written as {name.split('.')[1].upper()}", ["measure", work / name, "--json"],
              check=measured_as_body)
    cases = {"mm.obj": (v * 1000, f, "millimetres"), "cm.obj": (v * 100, f, "centimetres"),
             "perm.obj": (v[perm], f, "order"), "zero.obj": (v * 0, f, "one point"),
             "yup.obj": (v[:, [0, 2, 1]], f, "Z-up"), "faces.obj": (v, f[::-1], "face list"),
             "tiny.obj": (v * 0.01, f, "standing body"), "huge_extent.obj": (v * 5, f, "standing body"),
             "nan.obj": (np.where(np.arange(len(v))[:, None] == 5, np.nan, v), f, "NaN"),
             "3verts.obj": (v[:3], np.array([[0, 1, 2]]), "13718")}
    for name, (verts, faces, hint) in cases.items():
        write_mesh(work / name, verts, faces)
        p.cli(C, f"measure {name}", ["measure", work / name, "--json"], hint)
    (work / "big.obj").write_text("v 1e300 0 0\nv 1e999 0 0\nv 0 1 0\nf 1 2 3\n")
    (work / "quad.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    (work / "oob.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 9\n")
    (work / "short.obj").write_text("v 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n")
    (work / "trunc.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\n")
    (work / "empty.stl").write_bytes(b"")
    rng = np.random.default_rng(1)
    for suffix in ("obj", "ply", "stl", "off", "glb"):
        (work / f"garbage.{suffix}").write_bytes(rng.bytes(3000))
    for name, hint in (("big.obj", "NaN or infinite"), ("quad.obj", "triangulate"), ("oob.obj", "does not exist"),
                       ("short.obj", "3 coordinates"), ("trunc.ply", "could not be read"), ("empty.stl", "empty.stl"),
                       ("garbage.obj", "no vertices"), ("garbage.ply", "could not be read"),
                       ("garbage.stl", "garbage.stl"), ("garbage.off", "garbage.off"), ("garbage.glb", "garbage.glb")):
        p.cli(C, f"measure {name}", ["measure", work / name, "--json"], hint)
    m = ["--model", model_path]
    for name, hint in (("trunc.ply", "could not be read"), ("garbage.obj", "no points"), ("garbage.ply", "could not"),
                       ("empty.stl", "empty.stl"), ("mm.obj", "millimetres"), ("cm.obj", "centimetres"),
                       ("nan.obj", "NaN"), ("huge_extent.obj", "too large"), ("3verts.obj", "at least 200")):
        p.cli(C, f"fit-scan {name}", ["fit-scan", work / name, *m], hint)
    plane = np.column_stack([rng.uniform(0, 1, 1000), rng.uniform(0, 1.7, 1000), np.zeros(1000)])
    np.savetxt(work / "plane.xyz", plane)
    p.cli(C, "fit-scan a flat plane", ["fit-scan", work / "plane.xyz", *m], "degenerate")
    (work / "bad.xyz").write_text("1 2\n3 4 5\n")
    p.cli(C, "fit-scan a malformed .xyz", ["fit-scan", work / "bad.xyz", *m], "x y z")
    ico = trimesh.creation.icosphere(subdivisions=5)
    write_mesh(work / "ellipsoid.ply", ico.vertices * [0.2, 0.15, 0.85] + [0, 0, 0.85], ico.faces)
    p.cli(C, "fit-scan an ellipsoid 0.4 x 0.3 x 1.7 m", ["fit-scan", work / "ellipsoid.ply", *m, "-o",
                                                          work / "ellipsoid_fit.obj"], "not a body", limit=600)
    box = trimesh.creation.box((0.5, 0.3, 1.7))
    for _ in range(4):
        box = box.subdivide()
    write_mesh(work / "box.ply", box.vertices, box.faces)
    p.cli(C, "fit-scan a box 0.5 x 0.3 x 1.7 m", ["fit-scan", work / "box.ply", *m], "not a body", limit=600)
    pts = trimesh.Trimesh(v, f, process=False).sample(30000, seed=0) + rng.normal(0, 0.002, (30000, 3))
    np.savetxt(work / "body.xyz", pts)
    p.cli(C, "fit-scan a body's scan", ["fit-scan", work / "body.xyz", *m, "--json"], limit=600,
          check=lambda rc, out, err: (rc == 0 and abs(json.loads(out)["measurements"]["height"] -
                                                      body.measured["height"]) < 15, (out or err)[:120]))


def probe_files(p, model_path, work):
    from jaxbody.data.dataset import load_dataset
    from jaxbody.measurements.loading import load_definition, shipped_definition_path
    from jaxbody.model.file import load_model

    C = CATEGORIES[2]
    edits = {
        "density 1.0 (checksum recomputed)": (lambda h, a: h["definition"].update(density=1.0), "density"),
        "sex male on female arrays": (lambda h, a: h.update(sex="male"), "female ones"),
        "measurement names reversed": (lambda h, a: h.update(measurement_names=h["measurement_names"][::-1]),
                                       "measurement names"),
        "NaN in a basis": (lambda h, a: a.update({"rfe.basis": a["rfe.basis"] * np.nan}), "NaN"),
        "masks as floats": (lambda h, a: a.update(masks=a["masks"].astype(np.float32)), "booleans"),
        "path points out of range": (lambda h, a: a.update({"definition.point_vertices":
                                                            a["definition.point_vertices"] + 10**6}), "path points"),
        "methods a dict": (lambda h, a: h.update(methods={"x": 1}), "methods"),
        "no definition": (lambda h, a: h.pop("definition"), "definition"),
        "no methods": (lambda h, a: h.pop("methods"), "methods"),
        "no sex": (lambda h, a: h.pop("sex"), "sex"),
        "config a list": (lambda h, a: h.update(config=[1, 2]), "config"),
        "kinds a number": (lambda h, a: h["definition"].update(kinds=5), ""),
        "n_vertices a word": (lambda h, a: h["definition"].update(n_vertices="many"), ""),
        "template missing": (lambda h, a: a.pop("template"), "missing arrays"),
        "template as integers": (lambda h, a: a.update(template=a["template"].astype(np.int64)), "template"),
        "a basis of complex numbers": (lambda h, a: a.update({"rfe.w": a["rfe.w"].astype(np.complex64)}), "complex"),
        "test ids as numbers": (lambda h, a: a.update(test_ids=np.arange(len(a["test_ids"]))), "test_ids"),
        "faces out of range": (lambda h, a: a.update(faces=a["faces"] + 10**6), "faces"),
        "format version 99": (lambda h, a: h.update(format_version=99), "format version"),
        "another kind of file": (lambda h, a: h.update(format="jaxbody.BodyDataset"), "not a jaxbody.BodyModel"),
    }
    for name, (edit, hint) in edits.items():
        path = _rewrite(model_path, work / "m.npz", edit)
        p.api(C, f"model file: {name}", lambda path=path: load_model(path), hint)
    path = _rewrite(model_path, work / "m.npz", lambda h, a: h["definition"].update(density=1.0), checksum=False)
    p.api(C, "model file: header edited, checksum kept", lambda: load_model(path), "checksum")
    path = _rewrite(model_path, work / "m.npz", lambda h, a: None)
    raw = json.loads(str(np.load(path)["header"]))
    np.savez(work / "list.npz", header=np.array(json.dumps([raw])), **{k: v for k, v in np.load(model_path).items()
                                                                       if k != "header"})
    p.api(C, "model file: header a JSON list", lambda: load_model(work / "list.npz"), "JSON object")
    data = Path(model_path).read_bytes()
    (work / "half.npz").write_bytes(data[: len(data) // 2])
    p.api(C, "model file: truncated", lambda: load_model(work / "half.npz"), "truncated")
    (work / "random.npz").write_bytes(np.random.default_rng(0).bytes(5000))
    p.api(C, "model file: random bytes", lambda: load_model(work / "random.npz"), "not a .npz archive")
    np.save(work / "bare.npy", np.zeros(3))
    os.replace(work / "bare.npy", work / "bare.npz")
    p.api(C, "model file: a bare .npy", lambda: load_model(work / "bare.npz"), "bare array")
    np.savez(work / "pickle.npz", header=np.array([{"a": 1}], dtype=object))
    p.api(C, "model file: a pickled array", lambda: load_model(work / "pickle.npz"), "pickled")
    (work / "empty.npz").write_bytes(b"")
    p.api(C, "model file: empty", lambda: load_model(work / "empty.npz"), "")
    p.api(C, "model file: a folder", lambda: load_model(work), "folder")
    p.api(C, "model file: missing", lambda: load_model(work / "none.npz"), "no model file")
    p.api(C, "model file: path 123", lambda: load_model(123), "path")
    p.cli(C, "reshape --model random bytes", ["reshape", "height=165cm", "--model", work / "random.npz"],
          "not a .npz archive")
    from jaxbody.data.synth import synthesize

    ds = synthesize("female", 3, seed=1, progress=False)
    ds.save(work / "d.npz")
    for name, (edit, hint) in {
        "no provenance": (lambda h, a: h.pop("provenance"), "provenance"),
        "vertices cut short": (lambda h, a: a.update(vertices=a["vertices"][:, :5]), "faces refer"),
        "sex of another length": (lambda h, a: a.update(sex=a["sex"][:2]), "one entry per body"),
        "faces out of range": (lambda h, a: a.update(faces=a["faces"] + 10**6), "faces refer"),
        "NaN vertices": (lambda h, a: a.update(vertices=a["vertices"] * np.nan), "NaN"),
        "sex a made-up word": (lambda h, a: a.update(sex=np.array(["x"] * 3)), "sex must be"),
    }.items():
        path = _rewrite(work / "d.npz", work / "dd.npz", edit)
        p.api(C, f"dataset: {name}", lambda path=path: load_dataset(path), hint)
    p.api(C, "dataset: random bytes", lambda: load_dataset(work / "random.npz"), "not a .npz archive")
    p.api(C, "dataset: path 123", lambda: load_dataset(123), "path")
    path = _rewrite(shipped_definition_path("anny"), work / "def.npz", lambda h, a: h.update(density=1.0))
    p.api(C, "definition: density 1.0", lambda: load_definition(path), "density")
    p.api(C, "definition: random bytes", lambda: load_definition(work / "random.npz"), "not a .npz archive")
    p.api(C, "definition: path 1", lambda: load_definition(1), "path")
    p.api(C, "dataset: a good one round-trips", lambda: load_dataset(work / "d.npz"),
          check=lambda d: (len(d) == 3 and np.allclose(d.vertices, ds.vertices), "3 bodies, same vertices"))


def probe_api(p, model):
    import jaxbody
    from jaxbody.measurements.loading import load_definition
    from jaxbody.online.imputer import Imputer

    C = CATEGORIES[3]
    for name, req, hint in (("a complex number", {"height": 1650 + 2j}, "complex"),
                            ("a list of pairs", [("height", 1650)], "dict"),
                            ("a nested dict", {"height": {"v": 1650}}, "dict"),
                            ("a string", {"height": "1650"}, "string"),
                            ("a boolean", {"height": True}, "boolean"), ("None", None, "NoneType"),
                            ("a 2-D array", {"height": [[1600, 1700]]}, "shape"),
                            ("an empty list", {"height": []}, "empty"),
                            ("ragged batch", {"height": [1600, 1700], "weight": [60]}, "equal lengths"),
                            ("a misspelt name", {"heigth": 1650}, "did you mean"),
                            ("a number as name", {3: 1650}, "strings"),
                            ("NaN", {"height": float("nan")}, "not a number"),
                            ("inf", {"height": float("inf")}, "not a number"),
                            ("a negative weight", {"height": 1650, "weight": -10}, "positive"),
                            ("weight 0", {"height": 1650, "weight": 0}, "positive"),
                            ("BMI 10", {"height": 1650, "weight": 27.2}, "body mass index"),
                            ("a 30 cm chest", {"chest": 300}, "plausible range"),
                            ("height 1e12", {"height": 1e12}, "plausible range"),
                            ("strings in a batch", {"height": ["1600", "1700"]}, "strings"),
                            ("objects in a batch", {"height": [1600, None]}, "numbers")):
        p.api(C, f"reshape: {name}", lambda req=req: model.reshape(req), hint)
    p.api(C, "reshape: method foo", lambda: model.reshape({"height": 1650}, method="foo"), "method must be")
    p.api(C, "reshape: solver foo", lambda: model.reshape({"height": 1650}, solver="foo"), "solver must be")
    p.api(C, "reshape: exact with the reference solver",
          lambda: model.reshape({"height": 1650}, exact=True, solver="reference"), "collapsed")
    p.api(C, "reshape: impute=False with 2 given", lambda: model.reshape({"height": 1650, "weight": 60}, impute=False),
          "needs all 19")
    imp = model.imputer
    for name, q, kw, hint in (("height 1e12", {"height": 1e12}, {}, "beyond any adult"),
                              ("height -5", {"height": -5.0}, {}, "positive"),
                              ("a complex number", {"height": 1650 + 1j}, {}, "complex"),
                              ("a list of pairs", [("height", 1650)], {}, "dict"),
                              ("a batch as a dict", {"height": [1600.0, 1700.0]}, {}, "one person"),
                              ("draws 0", {"height": 1650.0}, {"draws": 0}, "draws must be"),
                              ("draws 1", {"height": 1650.0}, {"draws": 1}, "draws must be"),
                              ("draws 10^9", {"height": 1650.0}, {"draws": 10**9}, "draws must be"),
                              ("draws 2.5", {"height": 1650.0}, {"draws": 2.5}, "draws must be"),
                              ("an (m, 18) array", np.full((3, 18), np.nan), {}, "shape"),
                              ("inf in an array", np.full((1, 19), np.inf), {}, "inf"),
                              ("3000 queries x 1000 draws", np.full((3000, 19), np.nan), {"draws": 1000}, "split"),
                              ("BMI 150", {"height": 1500.0, "weight": 340.0}, {}, "body mass index")):
        p.api(C, f"impute: {name}", lambda q=q, kw=kw: imp.impute(q, **kw), hint)
    p.api(C, "load_model(123)", lambda: jaxbody.load_model(123), "path")
    p.api(C, "load_model(sex='f')", lambda: jaxbody.load_model(sex="f"), "sex must be")
    p.api(C, "load_definition(1)", lambda: load_definition(1), "path")
    p.api(C, "load_definition('foo')", lambda: load_definition("foo"), "no measurement definition")
    p.api(C, "synthesize(n=0)", lambda: jaxbody.synthesize("female", n=0), "n must be")
    p.api(C, "synthesize(n=2.5)", lambda: jaxbody.synthesize("female", n=2.5), "n must be")
    p.api(C, "synthesize(sex='x')", lambda: jaxbody.synthesize("x", n=2), "sex must be")
    x = np.abs(np.random.default_rng(0).normal(size=(50, 19))) * 100 + 500
    dup = x.copy()
    dup[:, 3] = dup[:, 2]
    const = x.copy()
    const[:, 4] = 7.0
    p.api(C, "Imputer.fit: a duplicated column", lambda: Imputer.fit(dup), "linearly dependent")
    p.api(C, "Imputer.fit: NaN", lambda: Imputer.fit(np.full((50, 19), np.nan)), "NaN")
    p.api(C, "Imputer.fit: 3 rows", lambda: Imputer.fit(x[:3]), "at least")
    p.api(C, "Imputer.fit: a constant column", lambda: Imputer.fit(const), "constant")
    p.api(C, "Imputer.fit: 18 columns", lambda: Imputer.fit(x[:, :18]), "(n, 19)")
    d = model.definition
    p.api(C, "measure: 10 vertices", lambda: jaxbody.measure(d, np.zeros((10, 3))), "13718")
    p.api(C, "measure: (V, 2) vertices", lambda: jaxbody.measure(d, np.zeros((model.n_vertices, 2))), "shape")
    p.api(C, "reshape: a typical request", lambda: model.reshape({"height": 1650, "weight": 60}),
          check=lambda b: (abs(b.measured["height"] - 1650) < 15 and not b.warnings,
                           f"height {b.measured['height']:.1f} mm, {len(b.warnings)} warnings"))
    p.api(C, "reshape: exact", lambda: model.reshape({"height": 1650, "weight": 60}, exact=True),
          check=lambda b: (abs(b.measured["height"] - 1650) < 0.5 and abs(b.measured["weight"] - 60) < 0.05,
                           f"{b.measured['height']:.2f} mm, {b.measured['weight']:.3f} kg"))
    p.api(C, "reshape: a batch of 3", lambda: model.reshape({"height": [1600, 1650, 1700]}),
          check=lambda b: (b.vertices.shape[0] == 3 and np.all(np.diff(b.measured["height"]) > 0), "3 bodies"))
    p.api(C, "reshape: a far-fetched request warns", lambda: model.reshape(
        {"height": 1650, "chest": 1450, "natural_waist": 600}),
        check=lambda b: (len(b.warnings) == 1 and "far outside" in b.warnings[0], "; ".join(b.warnings)[:150]))


def probe_app(p, models):
    from jaxbody.app.origin import POLICY_VIOLATION
    from jaxbody.app.remote import RemoteSession
    from jaxbody.app.server import BodyApp

    C = CATEGORIES[4]
    app = BodyApp(models, port=_free_port(), environment_map=False, allowed_origins=("https://proxy.example",))
    try:
        def session(origin="self"):
            r = RemoteSession(app.url, origin=app.url if origin == "self" else origin, timeout=60)
            r.wait_for(lambda r: "Height (cm)" in r.labels)
            return r

        def typed(text, until):
            def run():
                r = session()
                r.set_value("Measurements", text)
                r.click("Predict")
                r.wait_for(lambda r: any(until in c for c in r.contents.values()))
                return [c for c in r.contents.values() if until in c][0]
            return run

        for name, text, until, good in (
                ("empty input", "", "Nothing to predict", None), ("only spaces", "   ", "Nothing to predict", None),
                ("<b>bold</b> typed", "<b>bold</b>", "Could not read", lambda c: "<b>" not in c and "&lt;b&gt;" in c),
                ("<img onerror> typed", "<img src=x onerror=alert(1)>", "Could not read",
                 lambda c: "<img" not in c),
                ("a Markdown link typed", "[x](http://evil.example)", "Could not read", lambda c: "](" not in c),
                ("5000 characters", "height=165cm " * 400, "more than", None),
                ("an unknown name", "heigth=165cm", "unknown", None),
                ("weight=-10kg", "weight=-10kg height=165cm", "positive", None),
                ("BMI 10", "height=165cm weight=60lb", "body mass index", None),
                ("a 30 cm chest", "chest=30cm", "plausible range", None),
                ("a typical request", "height=165cm weight=60kg", "Predicted from", None)):
            check = (lambda c, good=good: (good(c), c[:150])) if good else (lambda c: (True, c[:150]))
            p.api(C, f"input box: {name}", typed(text, until), check=check, limit=120)
        for name, origin, refused in (("a foreign Origin", "http://evil.example", True), ("Origin null", "null", True),
                                      ("the app's own Origin", "self", False),
                                      ("no Origin (not a browser)", None, False),
                                      ("an allowed proxy Origin", "https://proxy.example", False),
                                      ("another port of this host", app.url.rsplit(":", 1)[0] + ":1", True)):
            def connect(origin=origin):
                try:
                    session(origin)
                except Exception as e:  # noqa: BLE001 - a refusal is a closed connection
                    return getattr(getattr(e, "rcvd", None), "code", repr(e))
                return "connected"

            p.api(C, f"WebSocket with {name}", connect, check=lambda got, refused=refused: (
                got == POLICY_VIOLATION if refused else got == "connected", f"{got}"), limit=120)

        def slider_out_of_range():
            r = session()
            r.set_value("Height (cm)", 10_000.0)
            r.wait_for(lambda r: any("(locked)" in c for c in r.contents.values()))
            return [c for c in r.contents.values() if "(locked)" in c][0]

        p.api(C, "slider moved far past its range", slider_out_of_range,
              check=lambda c: ("10000.0" not in c, "the body is built from the range's end"), limit=120)
    finally:
        app.stop()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def load_test(models, sessions=20, seconds=30.0):
    """``sessions`` tabs drag the height slider for ``seconds``; latency of each answer, and cross-talk."""
    from jaxbody.app.remote import RemoteSession
    from jaxbody.app.server import BodyApp

    app = BodyApp(models, port=_free_port(), environment_map=False)
    latencies, leaks, errors, open_sessions = [], [], [], []
    start = threading.Barrier(sessions)

    def tab(i):
        own = (150.0 + i, 150.0 + i + 0.85)  # this tab's heights (cm): no other tab's
        try:
            r = RemoteSession(app.url, origin=app.url, timeout=120)
            r.wait_for(lambda r: "Height (cm)" in r.labels)
            start.wait()
            if i == 0:
                open_sessions.append(len(app.sessions))  # every tab connected: one session each?
            stop, k = time.perf_counter() + seconds, 0
            while time.perf_counter() < stop:
                value = round(own[0] + 0.1 * (k % 9), 1)
                r.set_value("Height (cm)", value)
                latencies.append(r.wait_for(lambda r, v=value: any(f"| {v:.1f} (locked)" in c
                                                                    for c in r.contents.values())))
                for c in r.contents.values():
                    for shown in _LOCKED_HEIGHT.findall(c):
                        if not own[0] <= float(shown) <= own[1]:
                            leaks.append((i, shown))
                k += 1
            r.close()
        except Exception as e:  # noqa: BLE001 - reported, not raised
            errors.append(f"tab {i}: {type(e).__name__}: {e}")

    threads = [threading.Thread(target=tab, args=(i,)) for i in range(sessions)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    distinct = open_sessions[0] if open_sessions else 0
    app.stop()
    lat = np.array(latencies) * 1000
    return dict(sessions=sessions, seconds=seconds, answers=len(lat), wall_s=wall, errors=errors, leaks=len(leaks),
                p50=float(np.percentile(lat, 50)) if len(lat) else float("nan"),
                p90=float(np.percentile(lat, 90)) if len(lat) else float("nan"),
                p99=float(np.percentile(lat, 99)) if len(lat) else float("nan"),
                max=float(lat.max()) if len(lat) else float("nan"), distinct_sessions=distinct)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="the quick config's model, trained into a temporary folder")
    ap.add_argument("--out", default=str(ROOT / "docs" / "reliability.md"))
    args = ap.parse_args()
    from jaxbody.model.file import load_model

    t0 = time.time()
    female, male = _models(args.quick)
    models = {"female": load_model(female), "male": load_model(male)}
    p = Probe()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for step in (lambda: probe_cli(p, female, work / "cli"), lambda: probe_meshes(p, models["female"], female,
                                                                                      work / "mesh"),
                     lambda: probe_files(p, female, work / "files"), lambda: probe_api(p, models["female"]),
                     lambda: probe_app(p, models)):
            for sub in ("cli", "mesh", "files"):
                (work / sub).mkdir(exist_ok=True)
            step()
    load = load_test(models)
    write_doc(Path(args.out), p.rows, load, time.time() - t0, quick=args.quick)
    bad = [r for r in p.rows if r["outcome"] not in ("clean refusal", "correct")]
    print(f"{len(p.rows)} cases, {len(bad)} not clean; load test p50 {load['p50']:.0f} ms p99 {load['p99']:.0f} ms, "
          f"{load['leaks']} leaks; wrote {args.out}")
    return 0


def write_doc(path: Path, rows, load, seconds, *, quick):
    counts = {c: {o: 0 for o in OUTCOMES} for c in CATEGORIES}
    for r in rows:
        counts[r["category"]][r["outcome"]] += 1
    table = ["| category | tried | " + " | ".join(OUTCOMES) + " |", "|---|" + "---|" * (len(OUTCOMES) + 1)]
    for c in CATEGORIES:
        table.append(f"| {c} | {sum(counts[c].values())} | " + " | ".join(str(counts[c][o]) for o in OUTCOMES) + " |")
    total = {o: sum(counts[c][o] for c in CATEGORIES) for o in OUTCOMES}
    table.append(f"| all | {len(rows)} | " + " | ".join(str(total[o]) for o in OUTCOMES) + " |")
    not_clean = [r for r in rows if r["outcome"] not in ("clean refusal", "correct")]
    listing = ["| category | case | outcome | answer |", "|---|---|---|---|"]
    listing += [f"| {r['category']} | {r['case']} | {r['outcome']} | {r['detail'].replace('|', '/')} |" for r in rows]
    text = (TEMPLATE.replace("{{TABLE}}", "\n".join(table))
            .replace("{{RUN}}", f"{len(rows)} cases and the load test in {seconds:.0f} s on "
                                f"{'the quick config' if quick else 'the default models'}")
            .replace("{{NOT_CLEAN}}", "\n".join(f"- {r['category']}: {r['case']} ({r['outcome']}): {r['detail']}"
                                                 for r in not_clean) or "- none")
            .replace("{{LOAD}}", (f"{load['sessions']} sessions, {load['seconds']:.0f} s each, {load['answers']} "
                                  "slider "
                                  f"moves answered: latency p50 {load['p50']:.0f} ms, p90 {load['p90']:.0f} ms, "
                                  f"p99 {load['p99']:.0f} ms, max {load['max']:.0f} ms (from the move to the "
                                  f"session's own table showing it); {load['distinct_sessions']} sessions were open "
                                  f"while they ran; a session saw another's value {load['leaks']} times; "
                                  f"errors: {'; '.join(load['errors']) or 'none'}."))
            .replace("{{CASES}}", "\n".join(listing)))
    from jaxbody.data.atomic import atomic_write_bytes

    atomic_write_bytes(path, text.encode())


TEMPLATE = """# Reliability: what jaxbody checks and refuses

Written by `benchmarks/bad_input_probe.py` ({{RUN}}). Every number below is
from that run; rerun it to check them.

## The probe

Each case is what a careless or hostile user tries. "Clean refusal": a
documented error whose message holds the case's hint (what was wrong, how to
fix it); at the command line a non-zero exit and one line on stderr.
"Correct": a good case (a body written as STL and measured again, an output
written through a symlink, a typical request) answered right. The other
columns are failures.

{{TABLE}}

Cases not answered cleanly:

{{NOT_CLEAN}}

## Error types

- Bad input: `ValueError` (a message saying what was wrong and how to fix
  it); a value of the wrong type: `TypeError`. Damaged or foreign jaxbody
  files: `jaxbody.FileFormatError` (a `ValueError`), one message for every
  field (kind, version, checksum over header and arrays, each array's dtype,
  shape and finiteness, each header field, the training bodies' sex against
  the header's). A scan that cannot be fitted: `jaxbody.ScanError` (a
  `ValueError`). A missing file: `FileNotFoundError`; a file that cannot be
  written: `OSError` naming it. A solve that falls short:
  `jaxbody.ConvergenceError`, with its residual.
- A request far outside the population but possible is answered with a
  warning: `Body.warnings`, a `jaxbody.errors.PlausibilityWarning` from
  `Imputer.impute`, `warning:` lines on the CLI's stderr, a notice in the app.
- The CLI turns every one of these into one line on stderr: exit 2 for input
  and files, 3 for a solve or a fit that failed (argparse's own usage errors
  exit 2 too).

## What a request must be (`jaxbody.online.plausibility`, `jaxbody.measurements.request`)

- A dict of measurement names to real numbers (mm, kg), or to 1-D arrays of
  equal length for a batch (at most 10 000 000 people); names are checked
  (with the closest known one suggested), and strings, booleans, complex
  numbers, nested containers, 2-D or empty arrays are refused by type.
- Every value positive and finite; height within 546 to 2720 mm and weight
  within 2.1 to 635 kg (the adult records: Chandra Bahadur Dangi, Robert
  Wadlow, Lucia Zarate, Jon Brower Minnoch; Guinness World Records); each
  value within the model's plausible range (real people's extremes +- 3 std
  for the default models); the body mass index within 10 to 100 kg/m^2.
- The given values judged together: their Mahalanobis distance under the
  real people's Gaussian (the Imputer's) is refused beyond 30 std (the
  farthest of the release's 2748 real people lies 20.8 std out) and warned
  about when a Gaussian population would have fewer than 1 in 1000 as far
  out. The refusal names the value furthest from what the others make
  typical, and that typical value.
- Imputed values are checked the same way: a request whose imputation is
  not a positive number, or leaves the plausible range, is refused.
- `Imputer.impute`: draws from 2 to 1000, and draws x queries at most
  2 000 000 rows.

## Meshes and scans (`jaxbody.data.topology`, `jaxbody.data.mesh_io`, `jaxbody.inverse.scan`)

- Files: at most 2 GiB; a folder, an empty, truncated or garbage file is
  refused naming the file; OBJ faces must be triangles naming vertices that
  exist.
- `jaxbody measure`: coordinates finite; the definition's vertex count; the
  face list identical to Anny's shipped one (`jaxbody/data/anny_faces.npz`),
  or for another topology every face the weight is measured on present; a
  standing body's size (0.3 to 3 m along z, with a hint when it looks like mm
  or cm); Z-up (the z-extent at least half the largest); vertices in the
  topology's order (the median edge under 3 % of the height; a body's is
  0.4 %, shuffled vertices give tens of %). An STL keeps no vertex numbering:
  its corners are merged and renumbered from the face order, so a body
  written as STL measures as it was.
- `fit-scan`: 200 to 10 000 000 points, finite, not flat, 0.3 to 3 m across
  (with a hint for mm or cm); after the fit, a scan whose closest body is
  built from values, or measures, more than 30 std from real people (the same
  refusal distance as requests) is refused as not a body.

## Outputs and sizes

- `-o` is checked before any work: its suffix, a parent that is a file, a
  folder that cannot be written, a disk with less free space than the output
  needs, a process file-size limit (`ulimit -f`) below it.
- Writes are atomic: a temporary file `.<name>.<pid>.<random>.jaxbody-tmp`
  beside the target, renamed over it when complete and removed on any
  failure; one left by a killed process is removed by the next write of the
  same target. The result gets the umask's permissions, an overwrite too; a
  symlink is written through (the file it points to is replaced, the link
  stays).
- `jaxbody synth --n`: 1 to 50 000 bodies (8.2 GB of vertices at the top);
  `jaxbody impute --draws`: 2 to 1000.

## The app (`jaxbody.app`)

- `--port` and `--host` are tried before viser binds: a port out of range, a
  host that is not an address of this machine, a busy port (unless
  `--any-port`) exit at once with a message.
- The input box: empty input says so and leaves the body; at most 1000
  characters; everything typed is shown escaped (HTML and Markdown), never
  rendered; the request goes through the same checks as the API's.
- Every WebSocket's `Origin` must be the page the app served (the `Host` it
  was asked for), or a page allowed with `--allow-origin URL` (a reverse
  proxy's); others are closed with code 1008 before a session is made. A
  client without an `Origin` (not a browser) is let in.
- A slider value past the slider's range (only a scripted client can send
  one) is taken at the range's end.

### Load test

{{LOAD}}

Each session is a client of viser's WebSocket protocol
(`jaxbody.app.remote.RemoteSession`), not a browser, so the latency is the
server's (re-impute, reshape, measure, send) plus loopback, without drawing.
A "leak" is a session's own table showing a locked height from another
session's range.

## Every case

{{CASES}}
"""

if __name__ == "__main__":
    sys.exit(main())
