"""Online-stage speed benchmark (results in docs/reshape_speed.md).

On the cached default model (trained if missing), timed in one run:

- single-reshape latency, warm jit: the collapsed core (`reshape_vertices`),
  the full `model.reshape(dict)` call (validation, imputation, measuring the
  output), and the reference path (per-facet maps + CG solve, float32);
- batch throughput of the collapsed core for 1, 100 and 10 000 people, as one
  call returning all the meshes, and 10 000 people streamed in chunks of 100
  (each chunk's meshes handed on and dropped, as a server would);
- a re-implementation of the original release's way: a Python loop over facets
  building each facet's deformation from its selected measurements, then a
  prefactored scipy sparse LU solve;
- the core streamed in batches of 100 beside a plain numpy GEMM of the same
  shape ((100 x 20) x (20 x 3V), float32), in the same run;
- the Imputer: one query, 10 000 queries in one call, m = 20 draws of one;
- ``model.reshape`` end to end: one person, and 10 000 people in one call
  (measured values included, meshes built lazily), then their meshes streamed;
- exact mode (``exact=True``): one person, a batch, and on the held-out bodies
  the vertex error against the true body beside the plain body's, and the
  locality edits of docs/results.md;
- a command's start, in fresh processes as a user runs them: ``jaxbody --help``
  and a one-body ``jaxbody reshape ... -o body.obj`` with warm caches, and
  the same reshape with JAX's persistent cache off (what the caches save).

    python benchmarks/reshape_speed.py
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIT_RUNS = 3  # fresh fit-scan processes timed (each about 15 s)


def best_time(fn, repeat=20):
    fn()
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def command_times(runs=7, fit_runs=FIT_RUNS):
    """Wall times (s) of fresh ``jaxbody`` processes: {what: (best, median)}, after one unrecorded warm-up each."""
    # The command pip installed beside this Python (a version manager's shim on PATH adds its own start-up).
    beside = Path(sys.executable).parent / "jaxbody"
    on_path = shutil.which("jaxbody")
    exe = [str(beside)] if beside.exists() else [on_path] if on_path else [sys.executable, "-m", "jaxbody.cli"]
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        body = ["reshape", "--sex", "female", "height=165cm", "weight=60kg", "-o", str(Path(tmp) / "body.obj")]
        for what, args, env in (("help", ["--help"], {}), ("reshape", body, {}),
                                ("reshape, no persistent cache", body, {"JAXBODY_COMPILATION_CACHE": "0"})):
            times = []
            for i in range(runs + 1):
                t0 = time.perf_counter()
                subprocess.run(exe + args, check=True, capture_output=True, env=dict(os.environ, **env))
                if i:  # the first run fills the caches this machine keeps
                    times.append(time.perf_counter() - t0)
            out[what] = (min(times), float(np.median(times)))
        # One depth camera's scan of a held-out body of the default model, as a file a user hands the command.
        scan, out["fit-scan points"] = _single_view_scan(Path(tmp) / "scan.xyz")
        fit = ["fit-scan", str(scan), "--sex", "female", "--json"]
        times = []
        for i in range(fit_runs + 1):
            t0 = time.perf_counter()
            subprocess.run(exe + fit, check=True, capture_output=True, env=os.environ)
            if i:
                times.append(time.perf_counter() - t0)
        out["fit-scan"] = (min(times), float(np.median(times)))
    out["command"] = exe
    return out


def _single_view_scan(path: Path) -> tuple[Path, int]:
    """A single-view scan (2 mm noise, turned and shifted) of the default female model's 40th held-out body."""
    from jaxbody.evaluation.scans import scan_body
    from jaxbody.measurements.names import MEASUREMENT_NAMES
    from jaxbody.model.file import load_model

    model = load_model(sex="female")
    values = {k: float(v) for k, v in zip(MEASUREMENT_NAMES, np.asarray(model.test_measurements[40]))}
    v = np.asarray(model.reshape(values, impute=False).vertices, np.float64)
    scan = scan_body(v, np.asarray(model.faces), "single view", np.random.default_rng(40),
                     arm_shares=np.asarray(model.arm_shares))
    np.savetxt(path, scan["points"], fmt="%.6f")
    return path, len(scan["points"])


def stored_lift_read_time(space) -> float:
    """Seconds kept_lift takes to read the space's stored lift (its digest and the file), as every large exact-mode
    call does; refused when the cache holds none to read, rather than timing a build under that name."""
    import jax

    from jaxbody.model.space_measure import kept_lift, lift_path

    kept_lift(space)  # stored, if it was not
    path = lift_path(space)
    if path is None or not path.exists():
        raise SystemExit(f"no stored lift at {path}: the cache cannot be written, so its read cannot be timed")
    return best_time(lambda: jax.block_until_ready(kept_lift(space).volume), repeat=3)


def main():
    import scipy.sparse.linalg as spla

    from jaxbody.deformation.vertex_solve import make_solver, normal_matrix
    from jaxbody.evaluation.experiments import test_split
    from jaxbody.evaluation.report import LOCALITY_EDITS
    from jaxbody.measurements import MEASUREMENT_NAMES, measure_batch
    from jaxbody.measurements.plausibility import check_values
    from jaxbody.model.file import default_model_path, load_model
    from jaxbody.online.maps import features_of, reshape_vertices
    from jaxbody.online.reshape import reshape_vertices_reference
    from jaxbody.training.pipeline import config_dataset, load_config

    if not default_model_path("female").exists():
        from jaxbody.training.pipeline import train_from_config

        train_from_config("default")
    model = load_model(sex="female")
    truth = np.asarray(model.test_measurements)
    x1 = features_of(model, truth[0])

    core = best_time(lambda: reshape_vertices(model, x1, "rfe").block_until_ready(), repeat=200)
    given = {"height": float(truth[0, 1]), "weight": float(truth[0, 0]), "chest": float(truth[0, 3])}
    full = best_time(lambda: model.reshape(given, exact=False), repeat=20)
    solver = make_solver(np.asarray(model.template), np.asarray(model.faces))
    ref = best_time(lambda: reshape_vertices_reference(model, np.asarray(x1), "rfe", float64=False, solver=solver),
                    repeat=3)

    rng = np.random.default_rng(0)
    throughput = {}
    for n in (1, 100, 10_000):
        rows = truth[rng.integers(0, len(truth), n)]
        xb = features_of(model, rows)
        t = best_time(lambda: reshape_vertices(model, xb, "rfe").block_until_ready(), repeat=3 if n > 100 else 20)
        throughput[n] = n / t
    xs = features_of(model, truth[rng.integers(0, len(truth), 10_000)]).reshape(100, 100, -1)

    def stream():
        for chunk in xs:
            v = reshape_vertices(model, chunk, "rfe")
        return v

    streamed = 10_000 / best_time(lambda: stream().block_until_ready(), repeat=3)

    # The release's way: a Python loop over facets, then a prefactored sparse LU solve.
    mm = model.methods["rfe"]
    w, q0, masks = np.asarray(mm.w), np.asarray(mm.q0), np.asarray(model.masks)
    selected = [np.nonzero(m)[0] for m in masks]
    lap, a = normal_matrix(solver)
    lu = spla.splu(lap)
    heads, tails, facet = (np.asarray(v) for v in (solver.heads, solver.tails, solver.facet))
    vectors, weights = np.asarray(solver.vectors, np.float64), np.asarray(solver.weights, np.float64)
    template = np.asarray(model.template, np.float64)
    xn = np.asarray(x1, np.float64)

    def loop_and_lu():
        q = np.empty((len(masks), 3, 3))
        for f in range(len(masks)):  # deliberately per facet, as the release does
            s = selected[f]
            q[f] = (q0[f] + xn[s] @ w[f, s]).reshape(3, 3)
        targets = np.einsum("eij,ej->ei", q[facet], vectors)
        rhs = a.T @ (weights[:, None] * targets)
        v = lu.solve(rhs)
        return v - v.mean(0) + template.mean(0)

    loop = best_time(loop_and_lu, repeat=3)

    # The core beside a plain numpy GEMM of the same shape, streamed in batches of 100.
    mmd = model.methods["local_all"]
    lin, off = np.asarray(mmd.linear), np.asarray(mmd.offset)
    xs_np = [np.concatenate([np.asarray(c), np.ones((len(c), 1), np.float32)], 1) for c in xs]
    full_basis = np.concatenate([lin, off[None]]).astype(np.float32)

    def gemm_stream():
        for c in xs_np:
            out = c @ full_basis
        return out

    gemm = 10_000 / best_time(gemm_stream, repeat=3)

    def core_stream():
        for chunk in xs:
            v = reshape_vertices(model, chunk, "local_all")
        return v

    core_streamed = 10_000 / best_time(lambda: core_stream().block_until_ready(), repeat=3)
    product = jax.jit(lambda x: x @ mmd.linear + mmd.offset)

    def product_stream():
        for chunk in xs:
            v = product(chunk)
        return v

    product_streamed = 10_000 / best_time(lambda: product_stream().block_until_ready(), repeat=3)

    # The Imputer.
    q2 = {"height": float(truth[0, 1]), "weight": float(truth[0, 0])}
    imp_single = best_time(lambda: model.imputer.impute(q2), repeat=50)
    rows_q = np.full((10_000, 19), np.nan)
    pick = rng.integers(0, len(truth), 10_000)
    for j in (0, 1, 3):
        rows_q[:, j] = truth[pick, j]
    imp_batch = 10_000 / best_time(lambda: model.imputer.impute(rows_q), repeat=5)
    imp_draws = best_time(lambda: model.imputer.impute(q2, draws=20), repeat=10)

    # The public API, end to end.
    api_single = best_time(lambda: model.reshape(given, exact=False), repeat=50)
    plausibility = best_time(lambda: check_values(model.imputer, given), repeat=50)
    people = {k: truth[pick, MEASUREMENT_NAMES.index(k)] for k in ("height", "weight", "chest")}
    api_batch = 10_000 / best_time(lambda: model.reshape(people, exact=False), repeat=4)
    batch_body = model.reshape(people, exact=False)
    api_stream = 10_000 / best_time(lambda: [v for _, v in batch_body.iter_vertices()][-1], repeat=2)

    # Exact mode.
    exact_single = best_time(lambda: model.reshape(given, exact=True), repeat=20)
    some = {k: v[:1000] for k, v in people.items()}
    exact_batch = 1000 / best_time(lambda: model.reshape(some, exact=True), repeat=2)
    from jaxbody.model.maps import DEFAULT_METHOD
    from jaxbody.model.space_measure import lift
    from jaxbody.online.exact import LIFT_FROM

    space = model.exact_spaces[DEFAULT_METHOD]
    lift_time = best_time(lambda: jax.block_until_ready(lift(space).volume), repeat=3)
    read_time = stored_lift_read_time(space)
    # Every large call reads the stored lift (kept_lift): a model the cache holds none of builds it instead.
    exact_built = 1000 / (1000 / exact_batch - read_time + lift_time)
    few = {k: v[:LIFT_FROM - 1] for k, v in people.items()}
    exact_few = (LIFT_FROM - 1) / best_time(lambda: model.reshape(few, exact=True), repeat=2)
    sample = np.asarray(model.reshape(some).vertices[:256])
    measure_each = best_time(lambda: measure_batch(model.definition, sample), repeat=3) / len(sample)
    test = test_split(model, config_dataset(load_config("default"), "female", progress=False)[0])
    all19 = measure_batch(model.definition, test.vertices)
    request = {k: all19[:, i] for i, k in enumerate(MEASUREMENT_NAMES)}
    plain_body = model.reshape(request, impute=False, exact=False)
    exact_body = model.reshape(request, impute=False, exact=True)
    verr = {label: np.linalg.norm(b.vertices - test.vertices, axis=-1).mean() * 1000
            for label, b in (("plain", plain_body), ("exact", exact_body))}
    miss = {label: np.abs(np.stack([b.measured[k] for k in MEASUREMENT_NAMES], 1) - all19)
            for label, b in (("plain", plain_body), ("exact", exact_body))}
    edits = []
    base_values = np.asarray(model.train_measurements).mean(0)
    base = {k: float(v) for k, v in zip(MEASUREMENT_NAMES, base_values)}
    for name, delta in LOCALITY_EDITS.items():
        for ex in (False, True):
            b0 = model.reshape(base, impute=False, exact=ex)
            b1 = model.reshape(dict(base, **{name: base[name] + delta}), impute=False, exact=ex)
            change = np.array([b1.measured[k] - b0.measured[k] for k in MEASUREMENT_NAMES])
            i = MEASUREMENT_NAMES.index(name)
            others = np.delete(np.arange(19), [0, i])
            edits.append((name, delta, "exact" if ex else "plain", change[i], np.abs(change[others]).mean(),
                          np.abs(change[others]).max()))
    check = loop_and_lu()
    ours = np.asarray(reshape_vertices(model, x1, "rfe"), np.float64)
    check = check - check.min(0) * [0, 0, 1] - (check.min(0) + check.max(0)) / 2 * [1, 1, 0]
    agree = np.abs(check - ours).max() * 1000

    lines = [
        "# Online stage: reshape speed",
        "",
        f"Generated by `python benchmarks/reshape_speed.py` on the default female model "
        f"({model.n_vertices} vertices, {model.faces.shape[0]} facets), JAX on {jax.devices()[0].platform.upper()}, "
        "this 2-core machine; best of repeated runs, warm jit.",
        "",
        "| what | time | goal |",
        "|---|---|---|",
        f"| collapsed single reshape (`reshape_vertices`, features in, vertices out) | {core * 1e3:.3f} ms | "
        f"<= 1 ms: {'met' if core <= 1e-3 else 'missed'} |",
        f"| full `model.reshape(dict)` with 3 inputs (checks, MICE imputation, mesh, measuring it) | "
        f"{full * 1e3:.2f} ms | |",
        f"| reference path (per-facet maps + float32 CG solve) | {ref * 1e3:.0f} ms | |",
        f"| release's way (Python loop over facets + prefactored sparse LU) | {loop * 1e3:.0f} ms | |",
        "",
        "| batch | bodies per second (collapsed) |",
        "|---|---|",
    ]
    lines += [f"| {n} (one call) | {v:,.0f} |" for n, v in throughput.items()]
    lines += [f"| 10000 (chunks of 100) | {streamed:,.0f} |"]
    g = lambda ok: "met" if ok else "missed"  # noqa: E731
    lines += [
        "",
        "## Issue 15's goals (default method `local_all`, same run)",
        "",
        "| what | measured | goal |",
        "|---|---|---|",
        f"| Imputer, one query (2 given) | {imp_single * 1e3:.2f} ms | <= 1 ms: {g(imp_single <= 1e-3)} |",
        f"| Imputer, 10 000 queries in one call (3 given) | {imp_batch:,.0f} queries/s | >= 100 000: "
        f"{g(imp_batch >= 1e5)} |",
        f"| Imputer, m = 20 draws for one query | {imp_draws * 1e3:.1f} ms | <= 10 ms: {g(imp_draws <= 0.01)} |",
        f"| `model.reshape`, one person, 3 given (checks, imputation, vertices, measured values) | "
        f"{api_single * 1e3:.2f} ms | <= 2 ms: {g(api_single <= 2e-3)} |",
        f"| `model.reshape`, 10 000 people in one call, measured values included (meshes built on first access) | "
        f"{api_batch:,.0f} bodies/s | >= 10 000: {g(api_batch >= 1e4)} |",
        f"| the same batch's 10 000 meshes then streamed (`Body.iter_vertices`, blocks of 1000) | "
        f"{api_stream:,.0f} bodies/s | |",
        f"| core (`reshape_vertices`) streamed in batches of 100 | {core_streamed:,.0f} bodies/s | >= 30 000: "
        f"{g(core_streamed >= 3e4)} |",
        f"| numpy GEMM of the same shape, same batches | {gemm:,.0f} bodies/s | (the core at "
        f"{core_streamed / gemm:.0%} of it) |",
        f"| the core's vertex product alone, without the floor placement (jit) | {product_streamed:,.0f} bodies/s "
        "| (what limits the core: the bounding box for the floor) |",
        f"| exact mode, one person, 3 given | {exact_single * 1e3:.1f} ms | <= 20 ms: {g(exact_single <= 0.02)} |",
        f"| exact mode, 1000 people in one call (the body space's lift read from the cache, {read_time * 1e3:.0f} "
        f"ms of it) | {exact_batch:,.0f} bodies/s | >= 500: {g(exact_batch >= 500)} |",
        f"| the same, the lift built in the call instead (a model the cache holds no lift of; `jaxbody train` "
        f"stores the default method's; compilation and the write aside) | {exact_built:,.0f} bodies/s | "
        f">= 500: {g(exact_built >= 500)} |",
        f"| exact mode, {LIFT_FROM - 1} people in one call (fewer than LIFT_FROM: measured as meshes) | "
        f"{exact_few:,.0f} bodies/s | |",
        f"| lifting the body space (`jaxbody.model.space_measure.lift`, a model's first call of {LIFT_FROM} or "
        "more on a machine, unless `jaxbody train` stored it) | "
        f"{lift_time * 1e3:.0f} ms | |",
        "",
        f"Exact mode on the {len(all19)} held-out bodies (all 19 of each given, the paper's protocol): vertex error "
        f"against the true body {verr['exact']:.2f} mm, plain {verr['plain']:.2f} mm (must not get worse: "
        f"{g(verr['exact'] <= verr['plain'] * 1.02)}); largest miss of a requested length "
        f"{miss['exact'][:, 1:].max():.3f} mm (plain {miss['plain'][:, 1:].max():.1f} mm), of weight "
        f"{miss['exact'][:, 0].max():.3f} kg (plain {miss['plain'][:, 0].max():.2f} kg).",
        "",
        "Locality edits from the mean body, the other 18 held (docs/results.md's protocol):",
        "",
        "| edit | mode | achieved (mm) | other lengths: mean abs change (mm) | max (mm) |",
        "|---|---|---|---|---|",
    ]
    lines += [f"| {n} +{d:.0f} mm | {mode} | {a:+.1f} | {mean:.2f} | {mx:.2f} |" for n, d, mode, a, mean, mx in edits]
    lines += [
        "",
        "Where the missed goals stand and why (same run):",
        "",
        f"- Imputer batch: {1e6 / imp_batch:.0f} us a query, {imp_batch / 1e5:.0%} of the goal. A query has three "
        "parts: the conditional mean (a 19 x 19 solve), the sweep that confirms it (19 regression updates one "
        "after another: MICE itself, so it stays), and the Newton net's matrix, built and inverted for every "
        "query because a vmapped loop runs on the whole batch.",
        f"- `model.reshape` for one person: {api_single * 1e3:.2f} ms against 2 ms"
        + (f"; of it the joint plausibility check takes {plausibility * 1e3:.2f} ms (numpy) and the Imputer "
           f"{imp_single * 1e3:.2f} ms." if api_single > 2e-3 else " (met)."),
        f"- `model.reshape` for 10 000 people: {1e4 / api_batch:.2f} s"
        + (f" against 1 s; of it the imputation of the 16 missing values takes {1e4 / imp_batch:.2f} s (the "
           "Imputer's batch figure above), the rest the checks, the measurements from the features and the "
           "packing." if api_batch < 1e4 else " (met)."),
        f"- Core: the vertex product alone streams {product_streamed:,.0f} bodies/s, the core with its floor "
        f"placement {core_streamed:,.0f}: the bounding box (a second product and its reductions) costs the rest. "
        "A bounding box from a few candidate vertices was tried and dropped: on bodies far from the mean it "
        "missed the extreme vertex by centimetres.",
        f"- Exact batch: {1e3 / exact_batch:.2f} ms a body, {exact_batch / 500:.0%} of the goal. A body takes a "
        "Jacobian round, three chord steps and the final check. Measured as a mesh, each round costs "
        f"{measure_each * 1e3:.2f} ms a body here (mostly the volume over every triangle); a call of "
        f"{LIFT_FROM} or more measures in the lifted body space instead (path points and heights linear in the "
        "coordinates, the volume a cubic form: `jaxbody.model.space_measure`), after building it "
        f"({lift_time * 1e3:.0f} ms, once a machine, at training for the default models: `kept_lift` stores "
        "it, and each call reads it in "
        f"{read_time * 1e3:.0f} ms); fewer requests run "
        f"{exact_few:,.0f} bodies/s.",
        "",
        "How the batch figure is made: `model.reshape` of a batch returns the measured values at once, computed "
        "from the features (`jaxbody.online.basis_measure`: path points linear in the features, the volume a "
        "cubic form), and builds the meshes only when `vertices` is read or `iter_vertices` streams them; the "
        "first row is that call, the second the meshes streamed after it.",
    ]
    lines += [
        "",
        f"- Batched throughput for 10 000 people: {throughput[10_000]:,.0f} bodies/s as one call returning all "
        f"10 000 meshes (1.6 GB of fresh memory, whose first touch dominates), {streamed:,.0f} bodies/s "
        f"streamed in chunks of 100 (goal >= 10 000: {'met' if streamed >= 1e4 else 'missed'} streamed, "
        f"{'met' if throughput[10_000] >= 1e4 else 'missed'} as one call).",
        f"- **Collapsed single reshape vs the release's loop-and-LU way: {loop / core:,.0f}x faster** "
        f"(goal >= 200x: {'met' if loop / core >= 200 else 'missed'}); the two bodies agree within "
        f"{agree:.3f} mm.",
    ]
    starts = command_times()
    lines += [
        "",
        "## A command's start (issue 26, item 9)",
        "",
        f"Fresh processes as a user runs them (`{Path(starts['command'][0]).name}`, the installed command; a "
        "warm-up run first, then best and "
        "median of 7), the model and JAX's persistent cache warm; the last row turns the persistent cache off "
        "(`JAXBODY_COMPILATION_CACHE=0`: every program traced and compiled again). A warm one-body command is "
        "JAX's import (about 1 s here), loading the model, the traced programs read from "
        "`jaxbody.persistent_jit`'s store and their compilations from JAX's cache, and writing the OBJ.",
        "",
        "| command | best (s) | median (s) | goal |",
        "|---|---|---|---|",
        f"| `jaxbody --help` | {starts['help'][0]:.2f} | {starts['help'][1]:.2f} | <= 0.5 s: "
        f"{g(starts['help'][1] <= 0.5)} |",
        f"| `jaxbody reshape --sex female height=165cm weight=60kg -o body.obj` (exact, the default) | "
        f"{starts['reshape'][0]:.2f} | {starts['reshape'][1]:.2f} | <= 3 s: {g(starts['reshape'][1] <= 3.0)} |",
        f"| the same, JAX's persistent cache off | {starts['reshape, no persistent cache'][0]:.2f} | "
        f"{starts['reshape, no persistent cache'][1]:.2f} | |",
        f"| `jaxbody fit-scan scan.xyz --sex female --json` (one depth camera's scan of a held-out body, "
        f"{starts['fit-scan points']:,} points; "
        f"best and median of {FIT_RUNS}) | {starts['fit-scan'][0]:.2f} | {starts['fit-scan'][1]:.2f} | "
        "<= 20 s (issue 28): "
        f"{g(starts['fit-scan'][1] <= 20.0)} |",
        "",
        "The goals are judged on the median.",
    ]
    (ROOT / "docs" / "reshape_speed.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
