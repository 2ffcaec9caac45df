"""The bad-input probe: what a careless or hostile user tries, and how jaxbody answers; writes docs/reliability.md.

    python benchmarks/bad_input_probe.py [--quick] [--model-dir DIR] [--only KEY ...] [--out PATH]

Runs every case of its categories (CLI values and paths, mesh inputs, model
and dataset files, the Python API, the web app; and the second pass of issue
31: answered-body physics, batch rows, scanner coordinates, tilted and spiked
meshes, DNS rebinding, overflow, symlink loops, scenes with a floor) and sorts
each answer:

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

Every accepted answer that is a body (the API's, the CLI's written mesh, the
app's download) is re-measured by the probe on its own mesh and judged against
its request (:func:`judge`): the given values within the answer's tolerance
(exact mode: :data:`jaxbody.online.exact.TOLERANCE`, 0.5 mm and 0.05 kg; plain
mode: the miss is reported), the values the body claims to measure equal to
what its mesh measures, and the body inside the refusal limits (body mass
index within ``BMI_LIMITS``, Mahalanobis distance from real people below
``REFUSE_DISTANCE``, :mod:`jaxbody.measurements.plausibility`); else it is
accepted and wrong. An imputation is judged the same way (given values kept,
the filled-in person inside the limits).

Also runs the app's load test: 20 sessions on loopback, each dragging sliders
for 30 s through viser's WebSocket protocol (:mod:`jaxbody.app.remote`),
latency percentiles per answer, and whether any session ever saw another's
value. Uses the cached default models (``jaxbody train``); ``--quick`` trains
the small ``quick`` config instead, into a temporary folder; ``--model-dir``
takes the model-female.npz and model-male.npz of a folder (``jaxbody train
--config quick --out-dir DIR`` writes them). ``--only`` runs the named
categories alone (keys: see ``--help``), without the load test, and writes no
document unless ``--out`` is given.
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
_REQUEST_INDEX = re.compile(r"^request (\d+): ")
DOCUMENTED = (ValueError, TypeError, OSError)  # ValueError covers FileFormatError and ScanError
CATEGORIES = ("CLI values, paths", "mesh inputs (measure, fit-scan)", "model and dataset files", "Python API",
              "web app", "answered-body physics", "batch rows", "scanner coordinates", "tilted and spiked meshes",
              "DNS rebinding", "overflow", "symlink loops", "scenes with a floor")
KEYS = ("cli", "meshes", "files", "api", "app", "physics", "batch", "scanner", "tilt", "rebinding", "overflow",
        "symlinks", "scenes")  # --only, one per category
OUTCOMES = ("clean refusal", "unclear message", "traceback", "accepted and wrong", "hang", "correct")


class Refused(ValueError):
    """A refusal the probe reads off a wire (an HTTP status), sorted as the package's own refusals are."""


#: A shape fitted as a body is refused as no body (its gaps, its distance from real people) or, first, as a scan that
#: does not place a body (jaxbody.inverse.is_body.check_placed) or does not pin its lengths down (check_spread):
#: each says why.
_NO_BODY = ("not a body", "does not tell where the body stands", "does not measure the body")


def _holds(hint, text: str) -> bool:
    """Whether a message holds the case's hint: None holds for any message, a tuple when any of its hints is in it."""
    if hint is None:
        return True
    return any(h in text for h in ((hint,) if isinstance(hint, str) else hint))


class Probe:
    def __init__(self):
        self.rows = []

    def _finish(self, category, name, outcome, detail, rc=None):
        self.rows.append(dict(category=category, case=name, outcome=outcome, detail=detail[:200], rc=rc))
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

    def api(self, category, name, fn, hint=None, check=None, limit=300.0, may_refuse=False):
        """A Python call: refused with ``hint`` in the message, or (``check`` given) answered as check says.

        may_refuse: a refusal is as good as a right answer (a request whose body may lie outside the limits),
        sorted as one (clean with the hint, else unclear)."""
        box = self._timed(fn, limit)
        if box is None:
            return self._finish(category, name, "hang", f"no answer in {limit:.0f} s")
        if "error" in box:
            e = box["error"]
            text = f"{type(e).__name__}: {e}"
            if check is not None and not may_refuse:
                return self._finish(category, name, "accepted and wrong", "a good case was refused: " + text)
            if not isinstance(e, DOCUMENTED):
                return self._finish(category, name, "traceback", text)
            return self._finish(category, name, "clean refusal" if _holds(hint, str(e)) else "unclear message", text)
        if check is None:
            return self._finish(category, name, "accepted and wrong", f"answered: {str(box.get('value'))[:150]}")
        try:
            ok, what = check(box.get("value"))
        except Exception as e:  # noqa: BLE001 - an answer the probe cannot judge is not a right one
            ok, what = False, f"the answer could not be judged: {type(e).__name__}: {e}"
        return self._finish(category, name, "correct" if ok else "accepted and wrong", what)

    def cli(self, category, name, argv, hint=None, check=None, limit=300.0, may_refuse=False):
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
        if check is not None and not (may_refuse and rc != 0):
            try:
                ok, what = check(rc, out, err)
            except Exception as e:  # noqa: BLE001 - an answer the probe cannot judge is not a right one
                ok, what = False, f"rc {rc}; the answer could not be judged: {type(e).__name__}: {e}"
            return self._finish(category, name, "correct" if ok else "accepted and wrong", what, rc)
        if rc == 0:
            return self._finish(category, name, "accepted and wrong", f"rc 0: {out[:150]}", rc)
        if "Traceback" in err or len(lines) != 1:
            return self._finish(category, name, "traceback", err[-200:], rc)
        return self._finish(category, name, "clean refusal" if _holds(hint, err) else "unclear message", lines[0],
                            rc)


# --- judging an accepted answer: the body's own measurements against its request ---------------------------------


def tolerance() -> np.ndarray:
    """(19,) exact mode's tolerance, kg then mm (:mod:`jaxbody.online.exact`)."""
    from jaxbody.online.exact import TOLERANCE, UNITS

    return TOLERANCE * np.asarray(UNITS, np.float64)


def remeasure(model, vertices) -> np.ndarray:
    """(n, 19) what the answered bodies' own meshes ((V, 3) or (n, V, 3) metres) measure, mm and kg.

    Each body is moved to the origin in float64 first (its measurements do not depend on where it stands), so
    a body written in a scan's own coordinates is measured without float32's loss far from the origin."""
    from jaxbody.measurements.measure import measure_batch

    v = np.asarray(vertices, np.float64)
    v = v if v.ndim == 3 else v[None]
    return np.asarray(measure_batch(model.definition, v - v.mean(axis=1, keepdims=True)), np.float64)


def _rows(request) -> np.ndarray:
    """(n, 19) the request's given values (mm, kg), NaN where not given; names in any spelling."""
    from jaxbody.measurements.request import request_rows

    return request_rows(request)[0]


def limits_of(model, measured) -> tuple[list[str], str]:
    """What puts answered bodies ((n, 19) mm, kg) outside the refusal limits (empty: nothing), and a summary."""
    from jaxbody.measurements.names import MEASUREMENT_NAMES
    from jaxbody.measurements.plausibility import BMI_LIMITS, REFUSE_DISTANCE, distance

    m = np.atleast_2d(np.asarray(measured, np.float64))
    w, h = MEASUREMENT_NAMES.index("weight"), MEASUREMENT_NAMES.index("height")
    bmi = m[:, w] / (m[:, h] / 1000.0) ** 2
    far = np.array([distance(model.imputer, row)[0] for row in m])
    wrong = []
    for r in range(len(m)):
        which = f"body {r}: " if len(m) > 1 else "body: "
        if not np.isfinite(m[r]).all() or (m[r] <= 0).any():
            wrong.append(which + "measures a value that is not a positive number")
        elif not BMI_LIMITS[0] <= bmi[r] <= BMI_LIMITS[1]:
            wrong.append(which + f"BMI {bmi[r]:.1f} ({m[r, w]:.1f} kg at {m[r, h]:.0f} mm), outside {BMI_LIMITS[0]:g} "
                                 f"to {BMI_LIMITS[1]:g}")
        elif not far[r] < REFUSE_DISTANCE:
            wrong.append(which + f"{far[r]:.1f} std from real people, beyond {REFUSE_DISTANCE:g}")
    summary = (f"BMI {np.nanmin(bmi):.1f}" + (f" to {np.nanmax(bmi):.1f}" if len(m) > 1 else "") +
               f", {np.nanmax(far):.1f} std out")
    return wrong, summary


def judge(model, measured, request, *, exact: bool, reported=None) -> tuple[bool, str]:
    """An accepted answer judged against its request: (right, what).

    measured: (n, 19) what the answered bodies' meshes measure (:func:`remeasure`); request: what was asked;
    exact: whether the answer promised its given values (to :func:`tolerance`); reported: (n, 19) the values the
    answer says its bodies measure, or None. Wrong: a given value missed in exact mode, a claimed value its mesh
    does not measure, or a body outside the refusal limits (:func:`limits_of`).
    """
    from jaxbody.measurements.names import MEASUREMENT_NAMES, unit_of

    m = np.atleast_2d(np.asarray(measured, np.float64))
    rows = np.broadcast_to(_rows(request), m.shape)
    tol = tolerance()
    wrong, summary = limits_of(model, m)
    words = []
    given = ~np.isnan(rows)
    if given.any():
        miss = np.where(given, np.abs(m - np.where(given, rows, 0.0)), 0.0)
        r, i = np.unravel_index(int(np.argmax(np.where(given, miss / tol, -np.inf))), miss.shape)
        name, unit = MEASUREMENT_NAMES[i], unit_of(MEASUREMENT_NAMES[i])
        text = f"{name} {m[r, i]:.2f} {unit} for {rows[r, i]:g}"
        if exact and miss[r, i] > tol[i]:
            wrong.append(f"exact mode misses {text}, beyond its {tol[i]:g} {unit}")
        elif exact:
            words.append(f"given values met (worst {text})")
        else:
            words.append(f"plain mode misses by up to {miss[r, i]:.1f} {unit} ({text})")
    if reported is not None:
        claim = np.abs(np.atleast_2d(np.asarray(reported, np.float64)) - m)
        r, i = np.unravel_index(int(np.argmax(claim / tol)), claim.shape)
        if claim[r, i] > tol[i]:
            name = MEASUREMENT_NAMES[i]
            wrong.append(f"says its body measures {name} {reported[r][i]:.2f} {unit_of(name)}, its mesh measures "
                         f"{m[r, i]:.2f}")
    words.append(summary)
    return not wrong, "re-measured: " + "; ".join(wrong or words)


def reported_of(body) -> np.ndarray:
    """(n, 19) the values a Body says it measures."""
    from jaxbody.measurements.names import MEASUREMENT_NAMES

    return np.column_stack([np.atleast_1d(np.asarray(body.measured[k], np.float64)) for k in MEASUREMENT_NAMES])


def judge_body(model, body, request, *, exact: bool) -> tuple[bool, str]:
    """A Body the API answered, re-measured on its own mesh and judged (:func:`judge`)."""
    return judge(model, remeasure(model, body.vertices), request, exact=exact, reported=reported_of(body))


def judge_file(model, path, request, *, exact: bool, reported: dict | None = None) -> tuple[bool, str]:
    """A body the CLI wrote to ``path``, read back, re-measured and judged (:func:`judge`)."""
    from jaxbody.data.mesh_io import load_mesh
    from jaxbody.measurements.names import MEASUREMENT_NAMES

    v, _ = load_mesh(path)
    claim = None if reported is None else np.array([[reported[k] for k in MEASUREMENT_NAMES]], np.float64)
    return judge(model, remeasure(model, v), request, exact=exact, reported=claim)


def judge_imputation(model, values, request) -> tuple[bool, str]:
    """An imputation ((n, 19) mm, kg) judged: the given values kept, every filled-in person inside the limits."""
    v = np.atleast_2d(np.asarray(values, np.float64))
    rows = np.broadcast_to(_rows(request), v.shape)
    given = ~np.isnan(rows)
    kept = np.allclose(v[given], rows[given], rtol=1e-6, atol=0)
    wrong, summary = limits_of(model, v)
    if not kept:
        wrong.insert(0, "the given values were changed")
    return not wrong, "imputed: " + "; ".join(wrong or [summary])


def both(*results) -> tuple[bool, str]:
    """Several (ok, what) checks of one answer: right when all are."""
    return all(ok for ok, _ in results), "; ".join(what for _, what in results)


def _json(out: str) -> dict:
    return json.loads(out.strip().splitlines()[-1])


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


def probe_cli(p, model, model_path, work):
    C = CATEGORIES[0]
    m = ["--model", model_path]
    for values, hint in ((["weight=-10kg", "height=165cm"], "positive"), (["weight=0kg", "height=165cm"], "positive"),
                         (["chest=30cm"], "plausible range"), (["height=165cm", "weight=60lb"], "body mass index"),
                         (["weight=60"], "no unit"), (["height=1.6.5cm"], "not a number"),
                         (["height=abc"], "cannot read"),
                         (["height="], "cannot read"), (["=5cm"], "cannot read"), (["heigth=165cm"], "unknown"),
                         (["height=165furlong"], "not a length unit"), (["weight=65cm"], "not a weight unit"),
                         (["height=165cm", "height=170cm"], "twice"), (["height=nancm"], "not a finite number"),
                         (["height=infcm"], "not a finite number"), (["height=1e400cm"], "not a finite number"),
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
    p.cli(C, "reshape -o onto a symlink (written through)", ["reshape", "height=165cm", *m, "--no-exact", "-o",
                                                            work / "link.obj"],
          check=lambda rc, out, err: both((rc == 0 and (work / "link.obj").is_symlink() and
                                           "\nv " in target.read_text(), f"rc {rc}, link kept, target written"),
                                          judge_file(model, target, {"height": 1650.0}, exact=False)))
    p.cli(C, "reshape -o into new folders", ["reshape", "height=165cm", *m, "--no-exact", "-o",
                                                    work / "new" / "deep" / "b.ply"],
          check=lambda rc, out, err: both((rc == 0, f"rc {rc}"), judge_file(
              model, work / "new" / "deep" / "b.ply", {"height": 1650.0}, exact=False)))
    for n, hint in (("100000000", "--n must be"), ("0", "--n must be"), ("-5", "--n must be")):
        p.cli(C, f"synth --n {n}", ["synth", "--sex", "female", "--n", n, "-o", work / "x.npz"], hint)
    p.cli(C, "synth -o x.txt", ["synth", "--sex", "female", "--n", "2", "-o", work / "x.txt"], "must end in")
    p.cli(C, "synth -o under a file", ["synth", "--sex", "female", "--n", "2", "-o", work / "afile" / "x.npz"],
          "is a file")
    for d in ("1000000000", "0", "1", "-3"):
        p.cli(C, f"impute --draws {d}", ["impute", "height=165cm", *m, "--draws", d], "--draws must be")
    p.cli(C, "impute a typical request", ["impute", "height=165cm", "weight=60kg", *m, "--json"],
          check=lambda rc, out, err: both((rc == 0 and 40 < json.loads(out)["imputed"]["chest"] / 10 < 130, out[:80]),
                                          judge_imputation(model, _imputed_row(out), {"height": 1650, "weight": 60})))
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

    from jaxbody.data.mesh_io import save_mesh

    C = CATEGORIES[1]
    body = model.reshape({"height": 1650.0, "weight": 60.0}, exact=False)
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
        save_mesh(work / name, verts, faces)
        p.cli(C, f"measure a body written as {name.split('.')[1].upper()}", ["measure", work / name, "--json"],
              check=measured_as_body)
    # The same triangles listed in another order are the same surface (the definition reads vertices, and its
    # volume its own face list): measured as the body, not refused.
    save_mesh(work / "faces.obj", v, f[::-1])
    p.cli(C, "measure a body whose triangles are listed in reverse order", ["measure", work / "faces.obj", "--json"],
          check=measured_as_body)
    cases = {"mm.obj": (v * 1000, f, "millimetres"), "cm.obj": (v * 100, f, "centimetres"),
             "perm.obj": (v[perm], f, "order"), "zero.obj": (v * 0, f, "one point"),
             "yup.obj": (v[:, [0, 2, 1]], f, "Z-up"),
             "tiny.obj": (v * 0.01, f, "standing body"), "huge_extent.obj": (v * 5, f, "standing body"),
             "nan.obj": (np.where(np.arange(len(v))[:, None] == 5, np.nan, v), f, "NaN"),
             "3verts.obj": (v[:3], np.array([[0, 1, 2]]), "13718")}
    for name, (verts, faces, hint) in cases.items():
        if np.isfinite(verts).all():
            save_mesh(work / name, verts, faces)
        else:  # save_mesh refuses to write such a mesh: the file another program could have written
            (work / name).write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in verts.tolist())
                                     + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces.tolist()))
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
    save_mesh(work / "ellipsoid.ply", ico.vertices * [0.2, 0.15, 0.85] + [0, 0, 0.85], ico.faces)
    p.cli(C, "fit-scan an ellipsoid 0.4 x 0.3 x 1.7 m", ["fit-scan", work / "ellipsoid.ply", *m, "-o",
                                                          work / "ellipsoid_fit.obj"], _NO_BODY, limit=600)
    box = trimesh.creation.box((0.5, 0.3, 1.7))
    for _ in range(4):
        box = box.subdivide()
    save_mesh(work / "box.ply", box.vertices, box.faces)
    p.cli(C, "fit-scan a box 0.5 x 0.3 x 1.7 m", ["fit-scan", work / "box.ply", *m], _NO_BODY, limit=600)
    pts = trimesh.Trimesh(v, f, process=False).sample(30000, seed=0) + rng.normal(0, 0.002, (30000, 3))
    np.savetxt(work / "body.xyz", pts)
    p.cli(C, "fit-scan a body's scan", ["fit-scan", work / "body.xyz", *m, "--json", "-o", work / "body_fit.obj"],
          limit=600, check=lambda rc, out, err: judge_fit(model, rc, out, err, body.measured, work / "body_fit.obj"))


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
    from jaxbody.model.imputer import Imputer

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
                            ("NaN", {"height": float("nan")}, "must be a number"),
                            ("inf", {"height": float("inf")}, "not a number"),
                            ("a negative weight", {"height": 1650, "weight": -10}, "positive"),
                            ("weight 0", {"height": 1650, "weight": 0}, "positive"),
                            ("BMI 10", {"height": 1650, "weight": 27.2}, "body mass index"),
                            ("a 30 cm chest", {"chest": 300}, "plausible range"),
                            ("height 1e12", {"height": 1e12}, "plausible range"),
                            ("strings in a batch", {"height": ["1600", "1700"]}, "strings"),
                            ("objects in a batch", {"height": [1600, None]}, "numbers")):
        p.api(C, f"reshape: {name}", lambda req=req: model.reshape(req, exact=False), hint)
    p.api(C, "reshape: method foo", lambda: model.reshape({"height": 1650}, method="foo", exact=False),
          "method must be")
    p.api(C, "reshape: solver foo", lambda: model.reshape({"height": 1650}, solver="foo", exact=False),
          "solver must be")
    p.api(C, "reshape: exact with the reference solver",
          lambda: model.reshape({"height": 1650}, exact=True, solver="reference"), "collapsed")
    p.api(C, "reshape: impute=False with 2 given",
          lambda: model.reshape({"height": 1650, "weight": 60}, impute=False, exact=False), "needs all 19")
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
    typical, far = {"height": 1650, "weight": 60}, {"height": 1650, "chest": 1450, "natural_waist": 600}
    p.api(C, "reshape: a typical request", lambda: model.reshape(typical, exact=False),
          check=lambda b: both((abs(b.measured["height"] - 1650) < 15 and not b.warnings,
                                f"height {b.measured['height']:.1f} mm, {len(b.warnings)} warnings"),
                               judge_body(model, b, typical, exact=False)))
    p.api(C, "reshape: exact", lambda: model.reshape(typical, exact=True),
          check=lambda b: judge_body(model, b, typical, exact=True))
    p.api(C, "reshape: a batch of 3", lambda: model.reshape({"height": [1600, 1650, 1700]}, exact=False),
          check=lambda b: both((b.vertices.shape[0] == 3 and np.all(np.diff(b.measured["height"]) > 0), "3 bodies"),
                               judge_body(model, b, {"height": [1600, 1650, 1700]}, exact=False)))
    p.api(C, "reshape: a far-fetched request warns", lambda: model.reshape(far, exact=False),
          check=lambda b: both((len(b.warnings) == 1 and "far outside" in b.warnings[0], "; ".join(b.warnings)[:150]),
                               judge_body(model, b, far, exact=False)))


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
                ("a 30 cm chest", "chest=30cm", "plausible range", None)):
            check = (lambda c, good=good: (good(c), c[:150])) if good else (lambda c: (True, c[:150]))
            p.api(C, f"input box: {name}", typed(text, until), check=check, limit=120)
        p.api(C, "input box: a typical request", lambda: app_answer(app, "height=165cm weight=60kg"),
              check=judge_app, limit=120)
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


def _imputed_row(out: str) -> np.ndarray:
    """(1, 19) the person ``jaxbody impute --json`` printed: its given values and the imputed ones."""
    from jaxbody.measurements.names import MEASUREMENT_NAMES

    got = _json(out)
    values = {**got["imputed"], **got["given"]}
    return np.array([[values[k] for k in MEASUREMENT_NAMES]], np.float64)


def judge_fit(model, rc, out, err, truth: dict, path) -> tuple[bool, str]:
    """A fit-scan answer for a scan of a body measuring ``truth``: its height within 15 mm of the body's, and
    the completed body it wrote (``path``) inside the refusal limits."""
    if rc != 0:
        return False, f"rc {rc}: {(err or out).strip()[:150]}"
    height = _json(out)["measurements"]["height"]
    from jaxbody.data.mesh_io import load_mesh

    wrong, summary = limits_of(model, remeasure(model, load_mesh(path)[0]))
    ok = abs(height - truth["height"]) < 15 and not wrong
    return ok, f"height {height:.1f} mm for {truth['height']:.1f}; completed body: {'; '.join(wrong or [summary])}"


def _app_session(app, origin="self"):
    from jaxbody.app.remote import RemoteSession

    r = RemoteSession(app.url, origin=app.url if origin == "self" else origin, timeout=60)
    r.wait_for(lambda r: "Height (cm)" in r.labels)
    return r


def app_answer(app, text: str) -> dict:
    """``text`` typed into a new tab's input box and Predict pressed: the body the app then shows (and its
    Download button writes), re-built from the tab's session; a refusal on the page raises :class:`Refused`."""
    from jaxbody.app.page import MAX_INPUT_CHARS
    from jaxbody.measurements.units import parse_assignments
    from jaxbody.online.exact import TOLERANCE

    before = set(app.sessions)
    r = _app_session(app)
    try:
        (cid,) = set(app.sessions) - before
        r.set_value("Measurements", text)
        r.click("Predict")
        r.wait_for(lambda r: r.markdown_containing("Predicted from") or r.markdown_containing("Could not read"))
        refused = r.markdown_containing("Could not read")
        if refused:
            raise Refused(refused[0])
        s = app.sessions[cid]
        model = app.models[s.sex]
        meet = (np.ones(19, bool) if s.hold else s.locked) if s.exact else None
        with app.lock:
            verts, _, miss = app._render_values(model, s.method, s.values, meet)  # what Download OBJ sends
        shown = "".join(r.markdown_containing("Warning") + r.markdown_containing("Not exactly reachable"))
        return dict(model=model, vertices=verts, request=parse_assignments(text[:MAX_INPUT_CHARS].split()),
                    exact=s.exact and (miss is None or miss <= TOLERANCE), page=shown)
    finally:
        r.close()


def judge_app(answer: dict) -> tuple[bool, str]:
    """The app's answered body, re-measured and judged against what was typed (:func:`judge`)."""
    ok, what = judge(answer["model"], remeasure(answer["model"], answer["vertices"]), answer["request"],
                     exact=answer["exact"])
    return ok, what + (f"; the page warned: {answer['page'][:60]}" if answer["page"] else "")


# --- the second pass (issue 31) ------------------------------------------------------------------------------------

#: Hints: what put the body outside (its mass index, its distance from real people, a value's range, or a geometry
#: no body has, such as a waist above the crown: jaxbody.measurements.plausibility.BELOW).
BODY_REFUSAL = ("body mass index", "std from the population", "plausible range", "which no body has")


def probe_physics(p, models, model_path, work):
    """Requests whose body (the given values and the imputed ones together) may be no person's: each answer
    re-measured and judged, each refusal read for why."""
    from jaxbody.app.server import BodyApp

    C = CATEGORIES[5]
    model = models["female"]
    m = ["--model", model_path]
    requests = [{"weight": w} for w in (3, 5, 8, 12, 300)] + [
        {"height": 1225, "chest": 1900}, {"height": 2100, "chest": 700}, {"chest": 1900}, {"height": 1300,
                                                                                              "weight": 160}]
    for req in requests:
        for exact in (False, True):
            text = ", ".join(f"{k} {v}" for k, v in req.items())
            p.api(C, f"reshape {{{text}}} {'exact' if exact else 'plain'}",
                  lambda req=req, exact=exact: model.reshape(req, exact=exact), BODY_REFUSAL, may_refuse=True,
                  check=lambda b, req=req, exact=exact: judge_body(model, b, req, exact=exact))
    if "male" in models:
        p.api(C, "reshape {weight 3} exact, the male model", lambda: models["male"].reshape({"weight": 3}, exact=True),
              BODY_REFUSAL, may_refuse=True,
              check=lambda b: judge_body(models["male"], b, {"weight": 3}, exact=True))
    p.api(C, "reshape a batch {weight [60, 3, 70]} exact", lambda: model.reshape({"weight": [60, 3, 70]}, exact=True),
          ("request 1: ",), may_refuse=True,
          check=lambda b: judge_body(model, b, {"weight": [60, 3, 70]}, exact=True))
    for req in ({"weight": 3}, {"weight": 12}, {"height": 1225, "chest": 1900}):
        text = ", ".join(f"{k} {v}" for k, v in req.items())
        p.api(C, f"impute {{{text}}}", lambda req=req: model.imputer.impute(req), BODY_REFUSAL, may_refuse=True,
              check=lambda got, req=req: judge_imputation(model, got.values, req))
    for values, exact in ((["weight=3kg"], True), (["weight=12kg"], False), (["height=122.5cm", "chest=190cm"], True)):
        out = work / f"answer_{len(p.rows)}.obj"
        req = {k.split("=")[0]: float(k.split("=")[1][:-2]) * (1 if k.endswith("kg") else 10) for k in values}
        p.cli(C, f"reshape {' '.join(values)} {'--exact' if exact else '--no-exact'}",
              ["reshape", *values, *m, "--json", "-o", out, "--exact" if exact else "--no-exact"], BODY_REFUSAL,
              may_refuse=True, check=lambda rc, o, e, out=out, req=req, exact=exact: judge_file(
                  model, out, req, exact=exact, reported=_json(o)["measured"]))
    p.cli(C, "impute weight=3kg", ["impute", "weight=3kg", *m, "--json"], BODY_REFUSAL, may_refuse=True,
          check=lambda rc, o, e: judge_imputation(model, _imputed_row(o), {"weight": 3}))
    app = BodyApp(models, port=_free_port(), environment_map=False)
    try:
        for text in ("weight=3kg", "weight=12kg", "height=122.5cm chest=190cm"):
            p.api(C, f"app input box: {text}", lambda text=text: app_answer(app, text), BODY_REFUSAL,
                  check=judge_app, may_refuse=True, limit=120)
    finally:
        app.stop()


def far_rows(model, request) -> list[int]:
    """The rows of a batch request that are far-fetched on their own (each row judged alone, as one request)."""
    from scipy.stats import chi2

    from jaxbody.measurements.plausibility import WARN_SHARE, distance

    out = []
    for r, row in enumerate(_rows(request)):
        d, k = distance(model.imputer, row)
        if k and chi2.sf(d**2, k) < WARN_SHARE:
            out.append(r)
    return out


def judge_batch_warnings(model, body, request, *, exact: bool) -> tuple[bool, str]:
    """Each far-fetched row warned once, by its index, no other warned; and every body re-measured and judged."""
    warned = [int(m.group(1)) for w in body.warnings if (m := _REQUEST_INDEX.match(w))]
    far = far_rows(model, request)
    ok = warned == far and len(body.warnings) == len(far)
    return both((ok, f"far rows {far}, warned {warned} ({len(body.warnings)} warnings)"),
                judge_body(model, body, request, exact=exact))


def probe_batches(p, model):
    """Batches: every far-fetched row gets its own warning, indexed; a refusal names its row."""
    C = CATEGORIES[6]
    issue = {"neck": [450, 330, 455], "chest": [440, 900, 445]}
    rng = np.random.default_rng(2)
    n = 1005  # past one block of the reshape (jaxbody.online.reshape.CHUNK)
    mean = np.asarray(model.imputer.mean, np.float64)
    big = {"height": rng.normal(mean[1], 40, n), "weight": rng.normal(mean[0], 5, n)}
    big["weight"][[3, 1002]] = [45.0, 95.0]
    big["height"][[3, 1002]] = [1950.0, 1350.0]
    cases = (("the issue's 3 rows", issue, False), ("the issue's 3 rows", issue, True),
             ("5 rows, 3 far by different values", {"neck": [450, 330, 330, 330, 330],
                                                    "chest": [440, 900, 1500, 900, 900],
                                                    "natural_waist": [700, 700, 600, 700, 1400]}, False),
             ("2 rows, both far", {"neck": [450, 455], "chest": [440, 445]}, False),
             (f"{n} rows, 2 far (past the first block)", big, False))
    for name, req, exact in cases:
        # A far row may also make a body outside the limits (the plain body of neck 450 / chest 440 mm weighs 31 kg
        # at 1.77 m, a mass index of 10): refusing the batch then, naming the row and why, is right too.
        p.api(C, f"batch: {name} {'exact' if exact else 'plain'}", lambda req=req, exact=exact: model.reshape(
            req, exact=exact), BODY_REFUSAL, may_refuse=True,
            check=lambda b, req=req, exact=exact: judge_batch_warnings(model, b, req, exact=exact), limit=600)
    for name, req, hint in (
            ("a lone weight of 3 kg in row 1", {"weight": [60, 3, 70]}, "request 1: "),
            ("BMI 10 in row 1", {"height": [1650, 1650], "weight": [60, 27]}, "request 1: "),
            ("row 1 no person's (38 std)", {"neck": [330, 600], "chest": [900, 600], "natural_waist": [700, 1800]},
             "request 1: "),
            ("a chest of 30 cm in row 2", {"neck": [330, 330, 330], "chest": [900, 900, 300]}, "request 2"),
            ("NaN in row 1", {"neck": [330, float("nan")], "chest": [900, 900]}, "request 1")):
        p.api(C, f"batch: {name}", lambda req=req: model.reshape(req, exact=False), hint)


def write_ply_doubles(path, vertices, faces) -> None:
    """A binary PLY with float64 coordinates, as scanner software writes one (trimesh writes float32)."""
    v = np.asarray(vertices, "<f8")
    f = np.asarray(faces, "<i4")
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\nproperty double x\nproperty double y\n"
            f"property double z\nelement face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n")
    rows = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rows["n"], rows["i"] = 3, f
    Path(path).write_bytes(head.encode() + v.tobytes() + rows.tobytes())


def _moved(v: np.ndarray, offset) -> np.ndarray:
    return np.asarray(v, np.float64) + np.asarray(offset, np.float64)


def probe_scanner(p, model, model_path, work):
    """A body far from the origin (scanner or georeferenced coordinates): measured as at home, or refused."""
    import trimesh

    from jaxbody.data.mesh_io import save_mesh
    from jaxbody.data.topology import MAX_COORDINATE
    from jaxbody.measurements.measure import measure

    C = CATEGORIES[7]
    body = model.reshape({"height": 1650.0, "weight": 60.0}, exact=False)
    v, f = np.asarray(body.vertices, np.float64), np.asarray(body.faces)
    home = remeasure(model, v)[0]
    tol = tolerance()

    def same(got, what) -> tuple[bool, str]:
        miss = np.abs(np.asarray(got, np.float64) - home)
        i = int(np.argmax(miss / tol))
        return bool((miss <= tol).all()), f"{what}: largest difference from the body at home {miss[i]:.3f} (index {i})"

    def measured_as_home(rc, out, err):
        if rc != 0:
            return False, err.strip()[:150]
        from jaxbody.measurements.names import MEASUREMENT_NAMES

        got = _json(out)
        return same([got[k] for k in MEASUREMENT_NAMES], "measured")

    for offset, kind in (((1e5, 1e5, 0), "OBJ"), ((1e5, 1e5, 0), "PLY of doubles"), ((0, 0, 1e5), "OBJ"),
                         ((-1e6, 1e6, 50), "OBJ"), ((3e7, -3e7, 0), "PLY of doubles")):
        path = work / f"far_{len(p.rows)}.{kind[:3].lower()}"
        if kind == "OBJ":
            save_mesh(path, _moved(v, offset), f)
        else:
            write_ply_doubles(path, _moved(v, offset), f)
        p.cli(C, f"measure a body moved by {offset} m ({kind})", ["measure", path, "--json"], check=measured_as_home)
    # Files that hold float32 coordinates: 1e5 m out they are 8 mm apart, lost before jaxbody reads them.
    for kind, suffix in (("an STL", "stl"), ("a PLY of floats", "ply")):
        path = work / f"far32_{suffix}.{suffix}"
        # Written by another tool (trimesh's exporters, float32 coordinates in both): jaxbody's own writer refuses
        # an STL this far out and writes a PLY of doubles.
        path.write_bytes(trimesh.Trimesh(_moved(v, (1e5, 1e5, 0)), f, process=False).export(file_type=suffix))
        p.cli(C, f"measure a body moved by (1e5, 1e5, 0) m in {kind} (float32 coordinates)",
              ["measure", path, "--json"], ("float32", "precision", "single"), check=measured_as_home,
              may_refuse=True)
    path = work / "beyond.obj"
    save_mesh(path, _moved(v, (2 * MAX_COORDINATE, 0, 0)), f)
    p.cli(C, f"measure a body moved by {2 * MAX_COORDINATE:g} m", ["measure", path, "--json"], "from the origin")
    p.api(C, "jaxbody.measure of a body moved by (1e5, 1e5, 0) m (float64 vertices)",
          lambda: np.asarray(measure(model.definition, _moved(v, (1e5, 1e5, 0))), np.float64),
          check=lambda got: same(got, "measured"), may_refuse=True, hint="from the origin")
    rng = np.random.default_rng(3)
    pts = trimesh.Trimesh(v, f, process=False).sample(30000, seed=0) + rng.normal(0, 0.002, (30000, 3))
    np.savetxt(work / "far_scan.xyz", _moved(pts, (1e5, 1e5, 0)), fmt="%.6f")
    p.cli(C, "fit-scan a body's scan moved by (1e5, 1e5, 0) m", ["fit-scan", work / "far_scan.xyz", "--model",
                                                                 model_path, "--json", "-o", work / "far_fit.obj"],
          limit=600, check=lambda rc, out, err: judge_fit(model, rc, out, err, body.measured, work / "far_fit.obj"))

    def same_body_as_obj(rc, out, err):
        """The completed body written as PLY (float32 coordinates in trimesh's writer) against the OBJ one."""
        from jaxbody.data.mesh_io import load_mesh

        if rc != 0 or not (work / "far_fit.obj").exists():
            return False, f"rc {rc}: {(err or out).strip()[:150]}"
        apart = np.abs(load_mesh(work / "far_fit.ply")[0] - load_mesh(work / "far_fit.obj")[0]).max()
        return bool(apart <= tol[1] / 1000), f"the PLY's vertices lie up to {1000 * apart:.2f} mm from the OBJ's"

    p.cli(C, "fit-scan a body's scan moved by (1e5, 1e5, 0) m, -o a PLY", ["fit-scan", work / "far_scan.xyz",
                                                                          "--model", model_path, "--json", "-o",
                                                                          work / "far_fit.ply"],
          limit=600, check=same_body_as_obj)


def _rotation(axis, degrees: float) -> np.ndarray:
    """The rotation by ``degrees`` about ``axis`` (Rodrigues)."""
    a = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    t = np.radians(degrees)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * k @ k


def probe_bent_meshes(p, model, model_path, work):
    """A body tilted (refused beyond MAX_TILT, or measured as it is within it) or with vertices pulled out of
    its surface (refused as broken, naming the vertex)."""
    import trimesh

    from jaxbody.data.mesh_io import save_mesh
    from jaxbody.data.topology import MAX_TILT
    from jaxbody.measurements.names import MEASUREMENT_NAMES

    C = CATEGORIES[8]
    body = model.reshape({"height": 1650.0, "weight": 60.0}, exact=False)
    v, f = np.asarray(body.vertices, np.float64), np.asarray(body.faces)
    home = remeasure(model, v)[0]
    h = MEASUREMENT_NAMES.index("height")

    def within_tilt(rc, out, err):
        """A rotation keeps every length and the weight; the height (z-extent) reads a little off."""
        if rc != 0:
            return False, err.strip()[:150]
        got = np.array([_json(out)[k] for k in MEASUREMENT_NAMES])
        miss = np.abs(got - home)
        others = np.delete(miss / tolerance(), h)
        return bool(others.max() <= 1.0), (f"lengths and weight within {others.max():.2f} of the tolerance; height "
                                           f"{100 * (got[h] / home[h] - 1):+.2f} %")

    for axis, degrees in (((1, 0, 0), MAX_TILT / 2),):
        save_mesh(work / "tilt_ok.obj", v @ _rotation(axis, degrees).T, f)
        p.cli(C, f"measure a body tilted {degrees:g} deg about x (within {MAX_TILT:g})",
              ["measure", work / "tilt_ok.obj", "--json"], check=within_tilt)
    for axis, degrees in (((1, 0, 0), 2 * MAX_TILT), ((1, 0, 0), 20), ((1, 0, 0), -20), ((0, 1, 0), 20),
                          ((1, 1, 0), 20), ((1, 0, 0), 45)):
        path = work / f"tilt_{len(p.rows)}.obj"
        save_mesh(path, v @ _rotation(axis, degrees).T, f)
        p.cli(C, f"measure a body tilted {degrees:g} deg about {axis}", ["measure", path, "--json"], "leans")
    save_mesh(work / "lying.obj", v @ _rotation((1, 0, 0), 90).T, f)
    p.cli(C, "measure a body lying down (90 deg)", ["measure", work / "lying.obj", "--json"], "upright")
    crown = int(np.argmax(v[:, 2]))
    ring = np.unique(f[(f == 5000).any(1)])
    pair = [int(x) for x in f[0, :2]]
    for name, idx, pull, hint in (("vertex 5000 pulled 1 m up", [5000], (0, 0, 1.0), "vertex 5000 sticks out"),
                                  ("the crown pulled 1 m up", [crown], (0, 0, 1.0), f"vertex {crown} sticks out"),
                                  ("vertex 5000 pulled 30 cm sideways", [5000], (0.3, 0, 0), "vertex 5000 sticks out"),
                                  ("two neighbours pulled 1 m up", pair, (0, 0, 1.0), "sticks out"),
                                  (f"a vertex and its ring ({len(ring)}) pulled 1 m up", ring, (0, 0, 1.0),
                                   ("sticks out", "broken")),
                                  ("vertex 5000 pulled 1 m down", [5000], (0, 0, -1.0), "vertex 5000 sticks out")):
        spiked = v.copy()
        spiked[idx] += pull
        path = work / f"spike_{len(p.rows)}.obj"
        save_mesh(path, spiked, f)
        p.cli(C, f"measure a body with {name}", ["measure", path, "--json"], hint)
    spiked = v @ _rotation((1, 0, 0), MAX_TILT / 2).T
    spiked[5000, 2] += 1.0
    save_mesh(work / "tilt_spike.obj", spiked, f)
    p.cli(C, "measure a slightly tilted body with a spike", ["measure", work / "tilt_spike.obj", "--json"],
          "vertex 5000 sticks out")
    rng = np.random.default_rng(4)
    pts = trimesh.Trimesh(v, f, process=False).sample(30000, seed=0) + rng.normal(0, 0.002, (30000, 3))
    np.savetxt(work / "tilted_scan.xyz", pts @ _rotation((1, 0, 0), 20).T)
    p.cli(C, "fit-scan a body's scan tilted 20 deg (the fit stands it up)",
          ["fit-scan", work / "tilted_scan.xyz", "--model", model_path, "--json", "-o", work / "tilted_fit.obj"],
          limit=600, check=lambda rc, out, err: judge_fit(model, rc, out, err, body.measured, work / "tilted_fit.obj"),
          may_refuse=True, hint="leans")


def http_status(port: int, host: str | None, origin: str | None = None, upgrade: bool = True) -> tuple[int, str]:
    """(status, body) of the app on ``port`` answering a GET of / (a WebSocket upgrade) sent with these headers."""
    import socket

    import viser

    lines = ["GET / HTTP/1.1"] + ([f"Host: {host}"] if host is not None else [])
    if upgrade:
        lines += ["Upgrade: websocket", "Connection: Upgrade", "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==",
                  "Sec-WebSocket-Version: 13", f"Sec-WebSocket-Protocol: viser-v{viser.__version__}"]
    if origin is not None:
        lines.append(f"Origin: {origin}")
    with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
        s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
        head, _, rest = data.partition(b"\r\n\r\n")
        if not upgrade or not head.startswith(b"HTTP/1.1 101"):
            s.settimeout(2)
            with contextlib.suppress(OSError):
                while chunk := s.recv(65536):
                    rest += chunk
                    if len(rest) > 2**16:
                        break
    return int(head.split(b" ", 2)[1]), rest.decode(errors="replace")


def probe_rebinding(p, models):
    """Requests to the app whose Host is not one of the app's addresses (a page of another site, its name
    pointed at 127.0.0.1: DNS rebinding): refused before the page or the WebSocket, no session made."""
    from http import HTTPStatus

    from jaxbody.app.server import BodyApp

    C = CATEGORIES[9]
    app = BodyApp(models, port=_free_port(), environment_map=False, allowed_origins=("https://proxy.example",))
    port = app.server.get_port()
    evil = f"evil.example:{port}"
    try:
        def refused(host, origin=None, upgrade=True):
            def run():
                before = len(app.sessions)
                status, text = http_status(port, host, origin, upgrade)
                time.sleep(0.2)
                made = len(app.sessions) - before
                if status >= HTTPStatus.BAD_REQUEST and made == 0:
                    raise Refused(f"HTTP {status}: {text.strip()}")
                return f"HTTP {status}, {made} sessions made: {text.strip()[:100]}"
            return run

        for name, host, origin, upgrade in (
                ("the rebinding WebSocket (Host and Origin evil.example)", evil, f"http://{evil}", True),
                ("a WebSocket with Host evil.example, no Origin", evil, None, True),
                ("the page with Host evil.example", evil, None, False),
                ("a WebSocket with Host evil.example and the app's own Origin", evil, f"http://127.0.0.1:{port}", True),
                ("Host evil.example without a port", "evil.example", "http://evil.example", True),
                ("Host 127.0.0.1.evil.example", f"127.0.0.1.evil.example:{port}", None, True),
                ("Host localhost.evil.example", f"localhost.evil.example:{port}", None, False),
                ("Host 127.0.0.1:port@evil.example", f"127.0.0.1:{port}@evil.example", None, True),
                ("Host EVIL.EXAMPLE in capitals", f"EVIL.EXAMPLE:{port}", None, False)):
            p.api(C, name, refused(host, origin, upgrade), "DNS rebinding", limit=60)
        p.api(C, "no Host header", refused(None), "Host", limit=60)
        for name, host, origin, upgrade, want in (
                ("the app's own page and WebSocket", f"127.0.0.1:{port}", f"http://127.0.0.1:{port}", True, 101),
                ("localhost", f"localhost:{port}", f"http://localhost:{port}", True, 101),
                ("[::1] (IPv6 loopback by name)", f"[::1]:{port}", f"http://[::1]:{port}", True, 101),
                ("the allowed proxy's Host and Origin", "proxy.example", "https://proxy.example", True, 101),
                ("the page by localhost", f"localhost:{port}", None, False, 200)):
            p.api(C, f"allowed: {name}", lambda host=host, origin=origin, upgrade=upgrade: http_status(
                port, host, origin, upgrade), check=lambda got, want=want: (got[0] == want, f"HTTP {got[0]}"),
                limit=60)
    finally:
        app.stop()


def probe_overflow(p, model, model_path, work):
    """Numbers too large for a float, in the API, the Imputer and at the command line: refused as numbers."""
    from decimal import Decimal
    from fractions import Fraction

    import jaxbody

    C = CATEGORIES[10]
    big = 10**400
    for name, req in (("height 10**400", {"height": big}), ("weight 10**400", {"weight": big}),
                      ("height -10**400", {"height": -big}), ("10**400 in a batch", {"height": [1650, big]}),
                      ("a Fraction 10**400 / 3", {"chest": Fraction(big, 3)}),
                      ("Height (capital) 10**400", {"Height": big}),
                      ("an object array holding 10**400", {"height": np.array([1650, big], dtype=object)})):
        p.api(C, f"reshape: {name}", lambda req=req: model.reshape(req, exact=False), "not a finite number")
    p.api(C, "reshape: a Decimal 1e400", lambda: model.reshape({"height": Decimal("1e400")}, exact=False),
          ("not a finite number", "numbers"))
    imp = model.imputer
    for name, q in (("height 10**400", {"height": big}), ("weight -10**400", {"weight": -big}),
                    ("an (1, 19) array holding 10**400", np.array([[big] + [np.nan] * 18], dtype=object)),
                    ("a list of lists holding 10**400", [[big] + [float("nan")] * 18])):
        p.api(C, f"impute: {name}", lambda q=q: imp.impute(q), "not a finite number")
    p.api(C, "impute: draws 10**400", lambda: imp.impute({"height": 1650.0}, draws=big), "draws must be")
    p.api(C, "synthesize(n=10**400)", lambda: jaxbody.synthesize("female", n=big), "n must be")
    digits = "1" + "0" * 400
    m = ["--model", model_path]
    for values, hint in ((["height=1e400cm"], "not a finite number"), ([f"height={digits}cm"], "not a finite number"),
                         (["weight=1e400kg"], "not a finite number"), (["height=-1e400cm"], "not a finite number"),
                         (["chest=1e400in"], "not a finite number"), (["height=1e-400cm"], "positive")):
        p.cli(C, "reshape " + " ".join(v[:30] for v in values), ["reshape", *values, *m, "--json"], hint)
    p.cli(C, "impute height=1e400cm", ["impute", "height=1e400cm", *m, "--json"], "not a finite number")
    p.cli(C, "impute --draws 10**400", ["impute", "height=165cm", *m, "--draws", digits], "--draws must be")
    p.cli(C, "synth --n 10**400", ["synth", "--sex", "female", "--n", digits, "-o", work / "x.npz"], "--n must be")
    p.cli(C, "app --port 10**400", ["app", *m, "--port", digits], "--port must be", limit=60)


def probe_symlinks(p, model, model_path, work):
    """Output paths through symbolic links: a loop or a link to nowhere refused in one line, a chain written
    through."""
    import jaxbody
    from jaxbody.model.file import save_model

    C = CATEGORIES[11]
    m = ["--model", model_path]
    os.symlink("lb.obj", work / "la.obj")
    os.symlink("la.obj", work / "lb.obj")
    os.symlink("dl", work / "dl")
    os.symlink("nowhere", work / "dn")
    os.symlink("c2.obj", work / "c1.obj")
    os.symlink("c3.obj", work / "c2.obj")
    os.symlink("c1.obj", work / "c3.obj")
    os.symlink("loopdir2", work / "loopdir1")
    os.symlink("loopdir1", work / "loopdir2")
    os.symlink("ln.npz", work / "ln.npz")
    for name, target, hint in (("-o la.obj (la -> lb -> la)", work / "la.obj", "loops"),
                               ("-o dl/x.obj (dl -> dl)", work / "dl" / "x.obj", "loops"),
                               ("-o c1.obj (a loop of three links)", work / "c1.obj", "loops"),
                               ("-o loopdir1/sub/x.obj (two folders linked to each other)",
                                work / "loopdir1" / "sub" / "x.obj", "loops"),
                               ("-o dn/x.obj (dn -> nowhere)", work / "dn" / "x.obj", "does not exist")):
        p.cli(C, f"reshape {name}", ["reshape", "height=165cm", *m, "-o", target], hint)
    p.cli(C, "synth -o ln.npz (ln -> ln)", ["synth", "--sex", "female", "--n", "2", "-o", work / "ln.npz"], "loops")
    p.cli(C, "fit-scan -o la.obj (checked before the scan is read)",
          ["fit-scan", work / "none.xyz", *m, "-o", work / "la.obj"], "loops")
    body = model.reshape({"height": 1650.0}, exact=False)
    p.api(C, "save_mesh to la.obj", lambda: jaxbody.save_mesh(work / "la.obj", body.vertices, body.faces), "loops")
    p.api(C, "save_model to ln.npz", lambda: save_model(model, work / "ln.npz"), "loops")
    p.api(C, "Dataset.save to dl/x.npz", lambda: jaxbody.synthesize("female", n=1, progress=False).save(
        work / "dl" / "x.npz"), "loops")
    (work / "real").mkdir()
    (work / "real" / "t.obj").write_text("old")
    os.symlink("t.obj", work / "real" / "l2.obj")
    os.symlink("real/l2.obj", work / "l1.obj")
    os.symlink("absent.obj", work / "dangling.obj")
    p.cli(C, "reshape -o l1.obj (a chain of two links, written through)",
          ["reshape", "height=165cm", *m, "--no-exact", "-o", work / "l1.obj", "--json"],
          check=lambda rc, out, err: both((rc == 0 and (work / "l1.obj").is_symlink() and (work / "real" / "l2.obj")
                                           .is_symlink() and "\nv " in (work / "real" / "t.obj").read_text(),
                                           f"rc {rc}, links kept, t.obj written"),
                                          judge_file(model, work / "real" / "t.obj", {"height": 1650.0}, exact=False,
                                                     reported=_json(out)["measured"])))
    p.cli(C, "reshape -o dangling.obj (a link to a file not there yet: made through it)",
          ["reshape", "height=165cm", *m, "--no-exact", "-o", work / "dangling.obj"],
          check=lambda rc, out, err: both((rc == 0 and (work / "dangling.obj").is_symlink() and
                                           (work / "absent.obj").exists(), f"rc {rc}, link kept, absent.obj made"),
                                          judge_file(model, work / "absent.obj", {"height": 1650.0}, exact=False)))


def probe_scenes(p, model, model_path, work):
    """Scans of a body with more in view (a floor, a wall, a box): fitted right, or refused naming the
    background (fixing the fit itself is issue 21's)."""
    import trimesh

    C = CATEGORIES[12]
    body = model.reshape({"height": 1650.0, "weight": 60.0}, exact=False)
    v, f = np.asarray(body.vertices, np.float64), np.asarray(body.faces)
    rng = np.random.default_rng(5)
    pts = trimesh.Trimesh(v, f, process=False).sample(30000, seed=0) + rng.normal(0, 0.002, (30000, 3))
    lo, hi = v.min(0), v.max(0)
    centre = (lo + hi) / 2

    def floor(size, n=20000):
        return np.column_stack([centre[0] + rng.uniform(-size / 2, size / 2, n),
                                centre[1] + rng.uniform(-size / 2, size / 2, n), np.full(n, lo[2])])

    def wall(width, height, behind, n=20000):
        return np.column_stack([centre[0] + rng.uniform(-width / 2, width / 2, n), np.full(n, hi[1] + behind),
                                lo[2] + rng.uniform(0, height, n)])

    box = trimesh.creation.box((0.5, 0.5, 0.5)).sample(8000, seed=1) + [hi[0] + 0.4, centre[1], lo[2] + 0.25]
    for name, extra in (("a 0.8 x 0.8 m floor patch under the feet", floor(0.8, 5000)),
                        ("a 2 x 2 m floor", floor(2.0)), ("a 4 x 4 m floor", floor(4.0, 40000)),
                        ("a wall 0.3 m behind (2 m wide, 2.2 m tall)", wall(2.0, 2.2, 0.3)),
                        ("a floor and a wall (a corner)", np.concatenate([floor(2.0), wall(2.0, 2.2, 0.3)])),
                        ("a 0.5 m box beside it", box)):
        path = work / f"scene_{len(p.rows)}.xyz"
        np.savetxt(path, np.concatenate([pts, extra]))
        out = work / f"scene_{len(p.rows)}.obj"
        p.cli(C, f"fit-scan a body with {name}", ["fit-scan", path, "--model", model_path, "--json", "-o", out],
              "floor", may_refuse=True, limit=600,
              check=lambda rc, o, e, out=out: judge_fit(model, rc, o, e, body.measured, out))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="the quick config's model, trained into a temporary folder")
    ap.add_argument("--model-dir", default=None, help="a folder holding model-female.npz and model-male.npz")
    ap.add_argument("--only", nargs="+", choices=KEYS, default=None, metavar="KEY",
                    help=f"run these categories alone, without the load test ({', '.join(KEYS)})")
    ap.add_argument("--out", default=None, help="the document to write (default: docs/reliability.md on a full run; "
                                                "none with --only)")
    args = ap.parse_args()
    from jaxbody.model.file import load_model

    t0 = time.time()
    if args.model_dir:
        female, male = (Path(args.model_dir) / f"model-{sex}.npz" for sex in ("female", "male"))
    else:
        female, male = _models(args.quick)
    models = {"female": load_model(female), "male": load_model(male)}
    p = Probe()
    chosen = args.only or KEYS
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        steps = {
            "cli": lambda d: probe_cli(p, models["female"], female, d),
            "meshes": lambda d: probe_meshes(p, models["female"], female, d),
            "files": lambda d: probe_files(p, female, d),
            "api": lambda d: probe_api(p, models["female"]),
            "app": lambda d: probe_app(p, models),
            "physics": lambda d: probe_physics(p, models, female, d),
            "batch": lambda d: probe_batches(p, models["female"]),
            "scanner": lambda d: probe_scanner(p, models["female"], female, d),
            "tilt": lambda d: probe_bent_meshes(p, models["female"], female, d),
            "rebinding": lambda d: probe_rebinding(p, models),
            "overflow": lambda d: probe_overflow(p, models["female"], female, d),
            "symlinks": lambda d: probe_symlinks(p, models["female"], female, d),
            "scenes": lambda d: probe_scenes(p, models["female"], female, d),
        }
        for key in KEYS:
            if key in chosen:
                (work / key).mkdir()
                steps[key](work / key)
    found = facts(models["female"])
    load = load_test(models) if args.only is None else None
    out = args.out or (None if args.only else str(ROOT / "docs" / "reliability.md"))
    if out:
        write_doc(Path(out), p.rows, load, time.time() - t0, found,
                  models="the quick config" if args.quick else "the models of " + str(Path(female).parent)
                  if args.model_dir else "the default models")
    bad = [r for r in p.rows if r["outcome"] not in ("clean refusal", "correct")]
    counts = {o: sum(r["outcome"] == o for r in p.rows) for o in OUTCOMES}
    print(f"{len(p.rows)} cases, {len(bad)} not clean ({', '.join(f'{v} {k}' for k, v in counts.items() if v)})" +
          (f"; load test p50 {load['p50']:.0f} ms p99 {load['p99']:.0f} ms, {load['leaks']} leaks" if load else "") +
          (f"; wrote {out}" if out else ""))
    return 0


def _edge_share(vertices: np.ndarray, faces: np.ndarray) -> float:
    """The median edge length over the z-extent (what `jaxbody measure` checks the vertex order by)."""
    e = np.unique(np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1), axis=0)
    return float(np.median(np.linalg.norm(vertices[e[:, 0]] - vertices[e[:, 1]], axis=1)) / np.ptp(vertices[:, 2]))


def _first_accepted(try_value, values):
    """The first of ``values`` that ``try_value`` accepts (raises no ValueError), or None."""
    for x in values:
        try:
            try_value(x)
        except ValueError:
            continue
        return x
    return None


def _bisect(accepts, inside: float, outside: float, steps: int = 60) -> float:
    """The edge between a value ``accepts`` takes (inside) and one it refuses (outside)."""
    for _ in range(steps):
        mid = np.sqrt(inside * outside)
        inside, outside = (mid, outside) if accepts(mid) else (inside, mid)
    return inside


def facts(model) -> dict[str, str]:
    """Every figure of the document that is not a count of the run's cases: read from the package's limits as
    it runs, found by trying values against its checks, or measured on its bodies and data."""
    from http import HTTPStatus
    from types import SimpleNamespace

    from jaxbody.app.origin import POLICY_VIOLATION
    from jaxbody.app.page import MAX_INPUT_CHARS
    from jaxbody.data.mesh_io import MAX_FILE_BYTES, MAX_SCAN_POINTS
    from jaxbody.data.synth import MAX_BODIES
    from jaxbody.data.topology import (
        HEIGHT_RANGE,
        MAX_COORDINATE,
        MAX_EDGE_RATIO,
        MAX_EDGE_SHARE,
        MAX_RING_OFFSET,
        MAX_TILT,
        ring_offsets,
        tilt_degrees,
    )
    from jaxbody.inverse.scan import check_scan
    from jaxbody.measurements.plausibility import BMI_LIMITS, HUMAN_LIMITS, REFUSE_DISTANCE, WARN_SHARE, distance
    from jaxbody.measurements.real_people import MARGIN_FLOOR, MARGIN_STD, real_parameters, real_statistics
    from jaxbody.measurements.request import MAX_BATCH
    from jaxbody.model.imputer import MAX_DRAWN_ROWS, MAX_DRAWS

    def n(x) -> str:  # 10 000 000
        return f"{x:,}".replace(",", " ")

    out = {}
    far, people = [], 0
    for sex in ("female", "male"):
        st = real_statistics(sex)
        gaussian = SimpleNamespace(mean=st.mean, std=st.std, gram=st.corr * st.n, n=st.n)
        far += [distance(gaussian, row)[0] for row in real_parameters(sex)[2]]
        people += st.n
    out["PEOPLE"], out["FARTHEST_FITTED"] = n(people), f"{max(far):.1f}"
    out["MAX_BATCH"], out["MARGIN_STD"], out["MARGIN_FLOOR"] = n(MAX_BATCH), f"{MARGIN_STD:g}", f"{MARGIN_FLOOR:g}"
    (hl, hh), (wl, wh) = HUMAN_LIMITS["height"], HUMAN_LIMITS["weight"]
    out["HEIGHT_LIMITS"], out["WEIGHT_LIMITS"] = f"{hl:g} to {hh:g} mm", f"{wl:g} to {wh:g} kg"
    out["BMI_LIMITS"], out["REFUSE"] = f"{BMI_LIMITS[0]:g} to {BMI_LIMITS[1]:g}", f"{REFUSE_DISTANCE:g}"
    out["WARN"] = f"1 in {1 / WARN_SHARE:.0f}"
    min_draws = _first_accepted(lambda k: model.imputer.impute({"height": 1650.0}, draws=k), range(1, MAX_DRAWS + 1))
    out["DRAWS"], out["DRAWN_ROWS"] = f"{min_draws} to {MAX_DRAWS}", n(MAX_DRAWN_ROWS)
    tol = tolerance()
    out["TOLERANCE"] = f"{tol[1]:g} mm and {tol[0]:g} kg"
    out["FILE_GIB"] = f"{MAX_FILE_BYTES / 2**30:g}"
    out["HEIGHT_RANGE"] = f"{HEIGHT_RANGE[0]:g} to {HEIGHT_RANGE[1]:g} m"
    body = model.reshape({"height": 1650.0, "weight": 60.0}, exact=False)
    v, f = np.asarray(body.vertices, np.float64), np.asarray(body.faces)
    perm = np.random.default_rng(0).permutation(len(v))
    out["EDGE_SHARE"], out["BODY_EDGE"] = f"{100 * MAX_EDGE_SHARE:g}", f"{100 * _edge_share(v, f):.1f}"
    out["SHUFFLED_EDGE"] = f"{100 * _edge_share(v[perm], f):.0f}"  # the faces of the order they had
    out["MAX_TILT"], out["BODY_TILT"] = f"{MAX_TILT:g}", f"{tilt_degrees(v):.1f}"
    out["RING"], out["BODY_RING"] = f"{MAX_RING_OFFSET:g}", f"{ring_offsets(v, f).max():.2f}"
    e = np.unique(np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1), axis=0)
    lengths = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    out["EDGE_RATIO"], out["BODY_EDGE_RATIO"] = f"{MAX_EDGE_RATIO:g}", f"{lengths.max() / np.median(lengths):.1f}"
    out["MAX_COORDINATE"] = f"{MAX_COORDINATE:.0e}".replace("e+0", "e")
    ellipsoid = np.random.default_rng(1).normal(size=(2000, 3)) * [0.2, 0.15, 0.85]
    ellipsoid /= np.ptp(ellipsoid, axis=0).max()  # 1 m across

    def scan_ok(scale: float) -> bool:
        try:
            check_scan(ellipsoid * scale)
        except ValueError:
            return False
        return True

    out["SCAN_SIZE"] = f"{_bisect(scan_ok, 1.0, 1e-3):.2g} to {_bisect(scan_ok, 1.0, 1e3):.2g} m"
    min_points = _first_accepted(lambda k: check_scan(ellipsoid[:k]), range(1, len(ellipsoid) + 1))
    out["SCAN_POINTS"] = f"{min_points} to {n(MAX_SCAN_POINTS)}"
    out["MAX_BODIES"] = n(MAX_BODIES)
    out["BODIES_GB"] = f"{MAX_BODIES * len(v) * 3 * np.dtype(np.float32).itemsize / 1e9:.1f}"
    out["INPUT_CHARS"], out["POLICY"] = n(MAX_INPUT_CHARS), f"{POLICY_VIOLATION}"
    out["FORBIDDEN"] = f"{int(HTTPStatus.FORBIDDEN)}"
    return out


def write_doc(path: Path, rows, load, seconds, found: dict, *, models: str):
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
    rc = {r["case"]: r["rc"] for r in rows if r["rc"] is not None}
    found = dict(found, EXIT_INPUT=str(rc.get("reshape weight=60", "?")), EXIT_FIT=str(rc.get("fit-scan a flat plane",
                                                                                                "?")),
                 EXIT_USAGE=str(rc.get("reshape --method foo", "?")),
                 JUDGED=str(sum(any(w in r["detail"] for w in ("re-measured:", "imputed:", "completed body:"))
                                for r in rows)))
    text = TEMPLATE
    for key, value in found.items():
        text = text.replace("{{" + key + "}}", value)
    text = (text.replace("{{TABLE}}", "\n".join(table))
            .replace("{{RUN}}", f"{len(rows)} cases{' and the load test' if load else ''} in {seconds:.0f} s on "
                                f"{models}")
            .replace("{{NOT_CLEAN}}", "\n".join(f"- {r['category']}: {r['case']} ({r['outcome']}): {r['detail']}"
                                                 for r in not_clean) or "- none")
            .replace("{{LOAD}}", "Not run (`--only`)." if load is None else (
                f"{load['sessions']} sessions, {load['seconds']:.0f} s each, {load['answers']} slider "
                f"moves answered: latency p50 {load['p50']:.0f} ms, p90 {load['p90']:.0f} ms, "
                f"p99 {load['p99']:.0f} ms, max {load['max']:.0f} ms (from the move to the "
                f"session's own table showing it); {load['distinct_sessions']} sessions were open "
                f"while they ran; a session saw another's value {load['leaks']} times; "
                f"errors: {'; '.join(load['errors']) or 'none'}."))
            .replace("{{CASES}}", "\n".join(listing)))
    left = re.findall(r"\{\{\w+\}\}", text)
    if left:
        raise RuntimeError(f"the document's template has figures nothing computed: {sorted(set(left))}")
    from jaxbody.data.atomic import atomic_write_bytes

    atomic_write_bytes(path, text.encode())


TEMPLATE = """# Reliability: what jaxbody checks and refuses

Written by `benchmarks/bad_input_probe.py` ({{RUN}}). Every number below is
computed by that run: counted from its cases, measured on its bodies and the
shipped data, or read from the package's own limits (or found by trying values
against its checks) as it ran; rerun it to check them.

## The probe

Each case is what a careless or hostile user tries. "Clean refusal": a
documented error whose message holds the case's hint (what was wrong, how to
fix it); at the command line a non-zero exit and one line on stderr.
"Correct": a good case (a body written as STL and measured again, an output
written through a symlink, a typical request) answered right. The other
columns are failures.

Every accepted answer that is a body (the API's, the mesh the CLI wrote, the
body the app shows and downloads, the body a fit completes) is measured again
by the probe on its own mesh and judged against its request: in exact mode the
given values within the answer's tolerance ({{TOLERANCE}}); in plain mode
the miss is reported; the values the answer says its body measures equal to
what its mesh measures; and the body inside the refusal limits (body mass
index {{BMI_LIMITS}} kg/m^2, less than {{REFUSE}} std from real people).
Otherwise it counts as accepted and wrong. An imputation is judged the same
way (the given values kept, the filled-in person inside the limits).
{{JUDGED}} answers were judged so.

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
  In a batch every far-fetched request gets its own warning, named by its
  index (`request <i>: ...`).
- The CLI turns every one of these into one line on stderr: in this run exit
  {{EXIT_INPUT}} for input and files, {{EXIT_FIT}} for a solve or a fit that
  failed ({{EXIT_USAGE}} for argparse's own usage errors).

## What a request must be (`jaxbody.measurements.plausibility`, `jaxbody.measurements.request`)

- A dict of measurement names to real numbers (mm, kg), or to 1-D arrays of
  equal length for a batch (at most {{MAX_BATCH}} people); names are checked
  in any case, with dashes or spaces for underscores (with the closest known
  one suggested), and strings, booleans, complex numbers, nested containers,
  2-D or empty arrays are refused by type. A number too large for a float
  (an integer of hundreds of digits) is refused as not a finite number.
- Every value positive and finite; height within {{HEIGHT_LIMITS}} and
  weight within {{WEIGHT_LIMITS}} (the adult records: Chandra Bahadur Dangi,
  Robert Wadlow, Lucia Zarate, Jon Brower Minnoch; Guinness World Records);
  each value within the model's plausible range (real people's extremes +-
  {{MARGIN_STD}} std for the default models, the low end at least
  {{MARGIN_FLOOR}} of the smallest); the body mass index within
  {{BMI_LIMITS}} kg/m^2.
- The given values judged together: their Mahalanobis distance under the
  real people's Gaussian (the Imputer's) is refused beyond {{REFUSE}} std and
  warned about when a Gaussian population would have fewer than {{WARN}} as
  far out. (The farthest of the {{PEOPLE}} Anny bodies the shipped
  `real_people.npz` fits to the release's real people lies {{FARTHEST_FITTED}}
  std out; the raw tables are not shipped.) The refusal names the value
  furthest from what the others make typical, and that typical value.
- Imputed values are checked the same way: a request whose imputation is
  not a positive number, or leaves the plausible range, is refused.
- The answered body is judged too (`jaxbody.online.prepare.check_answer`):
  all the values it measures, given and imputed together, against the same
  body mass index and distance limits, so a lone weight a person cannot have
  at any height is refused though it is no combination at all.
- `Imputer.impute`: draws from {{DRAWS}}, and draws x queries at most
  {{DRAWN_ROWS}} rows.

## Meshes and scans (`jaxbody.data.topology`, `jaxbody.data.mesh_io`, `jaxbody.inverse.scan`)

- Files: at most {{FILE_GIB}} GiB; a folder, an empty, truncated or garbage
  file is refused naming the file; OBJ faces must be triangles naming vertices
  that exist.
- `jaxbody measure`: coordinates finite; the definition's vertex count; the
  face list identical to Anny's shipped one (`jaxbody/data/anny_faces.npz`),
  or for another topology every face the weight is measured on present; a
  standing body's size ({{HEIGHT_RANGE}} along z, with a hint naming each
  unit that would make it a standing body: mm, cm, inches, feet); Z-up (a
  body lying along y is refused: turn it upright); vertices in the topology's
  order (the median edge under {{EDGE_SHARE}} % of the height; this run's body
  has {{BODY_EDGE}} %, its vertices shuffled {{SHUFFLED_EDGE}} %). An STL
  keeps no vertex numbering: its corners are merged and renumbered from the
  face order, so a body written as STL measures as it was.
- Leaning and broken bodies: the long axis within {{MAX_TILT}} degrees of z
  (this run's body: {{BODY_TILT}}), else refused with how to level it; a
  vertex more than {{RING}} ring radii from the centre of its neighbours
  (this run's body: at most {{BODY_RING}}) or an edge more than
  {{EDGE_RATIO}} times the median (this run's body: {{BODY_EDGE_RATIO}}) is a
  spike, refused as a broken mesh naming the vertex.
- Scanner coordinates: a mesh is moved to the origin in float64 before it is
  measured or fitted in float32; coordinates beyond {{MAX_COORDINATE}} m from
  the origin are refused.
- `fit-scan`: {{SCAN_POINTS}} points, finite, not flat, {{SCAN_SIZE}}
  across (with a hint for mm or cm); a scan that does not tell where the
  body stands in it, or leaves the body's lengths nearly as uncertain as
  people vary, or fills the closest body's gaps, is refused
  (`jaxbody.inverse.is_body`, its thresholds `docs/scan_thresholds.md`); so
  is one whose closest body is built from values, or measures, more than
  {{REFUSE}} std from real people (the same refusal distance as requests),
  as not a body, saying the scan may hold a floor, a wall or other objects
  to crop away.

## Outputs and sizes

- `-o` is checked before any work: its suffix, a parent that is a file, a
  folder that cannot be written, a symbolic link that loops or points to
  nothing, a disk with less free space than the output needs, a process
  file-size limit (`ulimit -f`) below it.
- Writes are atomic: a temporary file `.<name>.<pid>.<random>.jaxbody-tmp`
  beside the target, renamed over it when complete and removed on any
  failure; one left by a killed process is removed by the next write of the
  same target. The result gets the umask's permissions, an overwrite too; a
  symlink is written through (the file it points to is replaced, the link
  stays).
- `jaxbody synth --n`: at most {{MAX_BODIES}} bodies ({{BODIES_GB}} GB of
  float32 vertices at the top); `jaxbody impute --draws`: {{DRAWS}}.

## The app (`jaxbody.app`)

- `--port` and `--host` are tried before viser binds: a port out of range, a
  host that is not an address of this machine, a busy port (unless
  `--any-port`) exit at once with a message.
- The input box: empty input says so and leaves the body; at most
  {{INPUT_CHARS}} characters; everything typed is shown escaped (HTML and
  Markdown), never rendered; the request goes through the same request
  checks as the API's (`jaxbody.online.prepare`).
- Every request's `Host` must name the app (the address it is bound to,
  `localhost`, `127.0.0.1`, `[::1]`, an IP address, or the host of an
  `--allow-origin` URL), else it is answered {{FORBIDDEN}} before the page is
  served or a WebSocket upgraded: a page of another site whose name now points
  at this machine (DNS rebinding) is refused. Every WebSocket's `Origin` must
  be the app's own page (a served host, and the very host and port asked
  for) or a page allowed with `--allow-origin URL` (a reverse proxy's); others
  are closed with code {{POLICY}} before a session is made. A client without
  an `Origin` (not a browser) is let in.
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
