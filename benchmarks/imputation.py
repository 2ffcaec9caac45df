"""Imputation benchmark (the paper's Sect. 2.1 experiment) on real measurements.

On ``../shared/spring/female_measurements.csv`` (1531 CAESAR-derived women),
with a seeded 80/20 split: for five input sets of growing size, impute the
other measurements of each held-out person with

- mean substitution,
- k-nearest neighbours (sklearn KNNImputer, k = 10, on standardized columns),
- jaxbody's MICE (JAX chained equations, fitted on the training rows),
- sklearn's IterativeImputer, fitted on the training rows plus all the
  queries at once (fitted on complete rows only, its transform runs a single
  chained-equation round, which is not MICE to convergence),
- the closed-form conditional Gaussian (direct regression of the unknowns on
  the knowns),

and report the MAE per measurement and the time per query. Also timed: the
original release's way, refitting IterativeImputer on the training rows plus
the query for every request. Writes docs/imputation.md and docs/imputation.csv.

    python benchmarks/imputation.py [--refit-queries 20]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from jaxbody.measurements import MEASUREMENT_NAMES
from jaxbody.model.imputer import Imputer

ROOT = Path(__file__).resolve().parents[1]
INPUT_SETS = {
    "height, weight": ["height", "weight"],
    "+ chest": ["height", "weight", "chest"],
    "+ natural waist, maximum hip": ["height", "weight", "chest", "natural_waist", "maximum_hip"],
    "+ neck, upper arm": ["height", "weight", "chest", "natural_waist", "maximum_hip", "neck", "upper_arm"],
    "+ crotch-knee-floor, shoulder-midhand, thigh": [
        "height", "weight", "chest", "natural_waist", "maximum_hip", "neck", "upper_arm",
        "crotch_knee_floor", "shoulder_to_midhand", "maximum_thigh"],
}


def read_real(path: Path) -> np.ndarray:
    table = np.genfromtxt(path, delimiter=",", names=True)
    return np.stack([table["weight_kg" if n == "weight" else n] for n in MEASUREMENT_NAMES], axis=1)


def conditional_gaussian(train, queries, known):
    mu, cov = train.mean(0), np.cov(train.T)
    k = np.array(known)
    u = ~k
    coef = np.linalg.solve(cov[np.ix_(k, k)], cov[np.ix_(k, u)])
    out = queries.copy()
    out[:, u] = mu[u] + (queries[:, k] - mu[k]) @ coef
    return out


def timed(fn, n_queries, repeat=3):
    fn()  # warm-up (jit compilation, caches)
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return out, best / n_queries


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--real", default=str(ROOT.parent / "shared" / "spring" / "female_measurements.csv"))
    ap.add_argument("--refit-queries", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    from sklearn.experimental import enable_iterative_imputer  # noqa: F401
    from sklearn.impute import IterativeImputer, KNNImputer

    data = read_real(Path(args.real))
    perm = np.random.default_rng(args.seed).permutation(len(data))
    n_test = len(data) // 5
    test, train = data[perm[:n_test]], data[perm[n_test:]]
    mu, sd = train.mean(0), train.std(0)

    mice = Imputer.fit(train)
    knn = KNNImputer(n_neighbors=10).fit((train - mu) / sd)

    rows, summary = [], []
    for set_name, names in INPUT_SETS.items():
        known = np.array([n in names for n in MEASUREMENT_NAMES])
        queries = np.where(known, test, np.nan)
        methods = {
            "mean": lambda: np.where(known, queries, mu),
            "knn": lambda: knn.transform((queries - mu) / sd) * sd + mu,
            "mice (jaxbody)": lambda: mice.impute(queries).values,
            "IterativeImputer": lambda: IterativeImputer(max_iter=30, random_state=0, tol=1e-4).fit_transform(
                np.vstack([train, queries]))[len(train):],
            "conditional Gaussian": lambda: conditional_gaussian(train, test, known),
        }
        maes = {}
        for method, fn in methods.items():
            out, per_query = timed(fn, len(queries))
            mae = np.abs(out - test)[:, ~known].mean(0)
            maes[method] = mae
            lengths = [i for i in np.nonzero(~known)[0] if MEASUREMENT_NAMES[i] != "weight"]
            rows.append((set_name, method, per_query, mae, np.abs(out - test)[:, lengths].mean()))
        best_other = min(v.mean() for k, v in maes.items() if k != "mice (jaxbody)")
        summary.append((set_name, maes["mice (jaxbody)"].mean(), best_other))
        print(set_name, {k: round(float(v.mean()), 2) for k, v in maes.items()})

    # The release's way: refit IterativeImputer on the training rows plus the query, per request.
    known = np.array([n in INPUT_SETS["+ chest"] for n in MEASUREMENT_NAMES])
    q = np.where(known, test[: args.refit_queries], np.nan)
    t0 = time.perf_counter()
    for row in q:
        IterativeImputer(max_iter=30, random_state=0, tol=1e-4).fit_transform(np.vstack([train, row]))[-1]
    refit = (time.perf_counter() - t0) / len(q)
    _, mice_single = timed(lambda: mice.impute({"height": float(test[0, 1]), "weight": float(test[0, 0]),
                                                "chest": float(test[0, 3])}), 1, repeat=20)
    mice_batch = next(r[2] for r in rows if r[0] == "+ chest" and r[1] == "mice (jaxbody)")

    lines = [
        "# Imputation benchmark",
        "",
        f"Generated by `python benchmarks/imputation.py`: {len(train)} training and {len(test)} held-out women of "
        "`female_measurements.csv` (seeded split). MAE over the held-out people of the measurements not given "
        "(mm; weight in kg is in the per-measurement CSV, not in the length averages below).",
        "",
        "## Length-average MAE (mm) of the imputed measurements",
        "",
        "| input set | " + " | ".join(methods) + " | MICE vs best other |",
        "|---|" + "---|" * (len(methods) + 1),
    ]
    for set_name, _, _ in summary:
        r = [x for x in rows if x[0] == set_name]
        best = min(x[4] for x in r if x[1] != "mice (jaxbody)")
        ours = next(x[4] for x in r if x[1] == "mice (jaxbody)")
        verdict = "within 1 %" if ours <= 1.01 * best else f"**{100 * (ours / best - 1):.1f} % worse**"
        lines.append(f"| {set_name} | " + " | ".join(f"{x[4]:.2f}" for x in r) + f" | {verdict} |")
    lines += [
        "",
        "## Time per query",
        "",
        "| input set | " + " | ".join(methods) + " |",
        "|---|" + "---|" * len(methods),
    ]
    for set_name in INPUT_SETS:
        r = [x for x in rows if x[0] == set_name]
        lines.append(f"| {set_name} | " + " | ".join(f"{x[2] * 1e6:.0f} us" for x in r) + " |")
    lines += [
        "",
        "(Batched: all held-out queries in one call, divided by their number; for IterativeImputer that call "
        "includes its fit on the training rows plus the queries.) Each row averages over the measurements that "
        "row leaves unknown, so rows are not comparable with each other; methods within a row are.",
        "",
        f"- jaxbody MICE, one query alone (dict in, dict out, warm jit): {mice_single * 1e3:.2f} ms; "
        f"batched: {mice_batch * 1e6:.0f} us per query.",
        f"- Refitting IterativeImputer on the training rows plus the query, per request (the original "
        f"release's way, {len(q)} requests): {refit * 1e3:.0f} ms per query.",
        f"- **Speed-up of jaxbody MICE over per-request refitting: {refit / mice_single:.0f}x for a single query, "
        f"{refit / mice_batch:.0f}x batched** (goal: 100x or more: "
        f"{'met' if refit / mice_single >= 100 else 'missed'}).",
    ]
    (ROOT / "docs" / "imputation.md").write_text("\n".join(lines) + "\n")
    with open(ROOT / "docs" / "imputation.csv", "w") as fh:
        fh.write("input_set,method,seconds_per_query," + ",".join(MEASUREMENT_NAMES) + "\n")
        for set_name, method, per_query, mae, _ in rows:
            known = np.array([n in INPUT_SETS[set_name] for n in MEASUREMENT_NAMES])
            full = np.full(19, np.nan)
            full[~known] = mae
            fh.write(f'"{set_name}",{method},{per_query:.3g},' + ",".join(
                "" if np.isnan(v) else f"{v:.3f}" for v in full) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
