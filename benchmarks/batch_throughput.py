"""What one node does on Ray: scans fitted and people reshaped per hour (writes docs/batch.md).

    python benchmarks/batch_throughput.py [--scans 6] [--people 5000] [--workers 2]

Scans: held-out bodies of the default female model (their real-people-like
measurements), sampled as 30 000 surface points with 2 mm noise, turned and
moved at random, written as .xyz and fitted by ``jaxbody.batch.run_scans`` on
a local Ray. People: a table drawn from the shipped real women's statistics
(height, weight, chest given), reshaped and imputed by ``run_table``. The
same synthetic-population caveat as docs/inverse.md holds for the scans.
"""

from __future__ import annotations

import argparse
import csv
import os
import re
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scans", type=int, default=6)
    ap.add_argument("--people", type=int, default=5000)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    args = ap.parse_args()
    import trimesh
    from scipy.spatial.transform import Rotation

    from jaxbody.batch import run_scans, run_table
    from jaxbody.compilation_cache import folder
    from jaxbody.measurements.names import MEASUREMENT_NAMES
    from jaxbody.measurements.real_people import real_statistics
    from jaxbody.model.file import default_model_path, load_model

    model = load_model(sex="female")
    # The workers read compiled solves from jaxbody's persistent compilation cache when an earlier run left them
    # (jaxbody.compilation_cache): a cold cache roughly doubles the fit-scan batch's wall time here.
    compiled = folder()
    cached = sum(1 for p in compiled.iterdir() if p.is_file()) if compiled.is_dir() else 0
    shown = str(compiled).replace(str(Path.home()), "~")
    rng = np.random.default_rng(0)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        scans = Path(tmp) / "scans"
        scans.mkdir()
        for i in range(args.scans):
            values = {k: float(v) for k, v in zip(MEASUREMENT_NAMES, np.asarray(model.test_measurements[i]))}
            body = model.reshape(values, impute=False)
            pts = trimesh.Trimesh(np.asarray(body.vertices, np.float64), np.asarray(body.faces),
                                  process=False).sample(30000, seed=i) + rng.normal(0, 0.002, (30000, 3))
            pts = pts @ Rotation.random(random_state=i).as_matrix().T + rng.uniform(-1, 1, 3)
            np.savetxt(scans / f"scan{i:03d}.xyz", pts, fmt="%.5f")
        fits = run_scans(str(scans), Path(tmp) / "fits", default_model_path("female"), sex="female",
                         workers=args.workers, progress=False)
        st = real_statistics("female")
        cov = st.corr * np.outer(st.std, st.std)
        people = rng.multivariate_normal(st.mean, cov, size=args.people)
        table = Path(tmp) / "people.csv"
        with open(table, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["id", "height", "weight", "chest"])
            for i, p in enumerate(people):
                w.writerow([f"p{i:06d}", f"{p[1]:.1f}", f"{p[0]:.2f}", f"{p[3]:.1f}"])
        reshaped = run_table(table, Path(tmp) / "bodies", default_model_path("female"), kind="reshape", sex="female",
                             workers=args.workers, progress=False)
        imputed = run_table(table, Path(tmp) / "imputed", default_model_path("female"), kind="impute", sex="female",
                            workers=args.workers, progress=False)
    for name, s in (("fit-scan", fits), ("reshape", reshaped), ("impute", imputed)):
        median = s["median_item_seconds"] if s["median_item_seconds"] is not None else "-"
        rows.append(f"| {name} | {s['total']} | {s['succeeded']} | {len(s['failed'])} | {s['seconds']:.1f} | "
                    f"{s['per_hour']:.0f} | {median} |")
        print(rows[-1], flush=True)
    failures = []
    for name, s in (("fit-scan", fits), ("reshape", reshaped), ("impute", imputed)):
        kinds = {}
        for f in s["failed"]:  # grouped by the message with its numbers left out
            kinds.setdefault(re.sub(r"[-+]?\d[\d.e+-]*", "#", f["error"])[:70], []).append(f)
        failures += [f"- {name}: {len(v)} x {k} ... (e.g. {v[0]['input']}: {v[0]['error'][:160]})"
                     for k, v in kinds.items()]
    doc = f"""# Batch jobs on Ray: what one node does

Written by `python benchmarks/batch_throughput.py --scans {args.scans} --people {args.people} --workers
{args.workers}` on this machine ({os.cpu_count()} cores, a local Ray with {args.workers} workers),
{time.strftime('%Y-%m-%d')}. Wall times include
starting Ray, each worker's imports and its loading of the model (once per worker), and compiling what jaxbody's
persistent compilation cache (`{shown}`) did not hold: {cached} entries when the run began
({"so every worker compiled the fit and the reshape" if not cached else "left by earlier runs"}).

| job | items | done | failed | wall (s) | per hour | median seconds per scan |
|---|---|---|---|---|---|---|
{chr(10).join(rows)}

Scans: held-out bodies of the default female model, 30 000 points with 2 mm noise, turned and moved at random
(a best case: the bodies come from the model's own population). People: drawn from the shipped real women's
statistics, height, weight and chest given; reshape writes a mesh (OBJ) and a JSON of the values per person.
A Gaussian's tails hold combinations no person has, and the plausibility checks refuse them
(`docs/reliability.md`); those are the failures:

{chr(10).join(failures) or "- none"}

## Running it

    jaxbody fit-scan scans/ --sex female --out-dir fits/           # a folder; or a .txt list, or "scans/*.ply"
    jaxbody reshape --table customers.csv --out-dir bodies/         # columns: id and measurement names (mm, kg)
    jaxbody impute --table customers.parquet --out-dir measurements/

Every output is written atomically and named after its input, so a rerun skips what is done; a scan or row that
fails is listed with its error in `OUT/summary.json` (the command exits 3 and says how many), and the others go
on. On a cluster: `ray start --head` on one node and `ray start --address=HEAD:6379` on the others (each with
jaxbody installed and the model file at the same path, e.g. `--model /shared/model-female.npz`), then the same
command with `--address HEAD:6379` from any of them; the tasks spread over every node's cores.
"""
    (ROOT / "docs" / "batch.md").write_text(doc)
    print("wrote docs/batch.md")


if __name__ == "__main__":
    main()
