"""Derive the refusal distance of requests on half of the real people; check it on the other half.

A request whose given values lie more than REFUSE_DISTANCE std (Mahalanobis,
:func:`jaxbody.measurements.plausibility.distance`) from real people is refused
as no person; :mod:`jaxbody.measurements.plausibility` reads the value from
``jaxbody/measurements/refuse_distance.json``, which this tool writes. It must
be farther out than any real person a model will be asked for, and those are
people its Imputer never saw: in-sample distances understate them (a table's
own extremes pull its statistics toward themselves), so the choice is made on
out-of-sample distances.

Each sex's table (the SPRING release's CAESAR-derived people, ``../shared/spring``)
is split in two halves with ``--seed``:

- set: ``--splits`` times, the set half is cut in two random quarters; each
  quarter's Imputer (``Imputer.from_statistics`` of its rows) judges the other
  quarter, all 19 given (a subset of the values never lies farther: the
  distance of a marginal is at most the whole's). REFUSE_DISTANCE is the
  largest distance of any person so judged, over both sexes, rounded up to a
  whole std. An Imputer of a quarter of a table has noisier statistics than
  the shipped one (all of it), so its out-of-sample distances are if anything
  larger: the choice leans toward accepting people.
- check: the set half's Imputer judges every person of the check half, all 19
  given and random subsets, by the whole request check
  (:func:`jaxbody.measurements.plausibility.check_request`, the body mass index
  and the geometry rules included); none may be refused. What the distance
  buys is shown on the same people with one value typed in the wrong unit.

    python tools/derive_refuse_distance.py [--seed 0] [--splits 100]
    # writes jaxbody/measurements/refuse_distance.json and docs/refuse_distance.md
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from jaxbody.data.atomic import atomic_write_bytes
from jaxbody.measurements import plausibility
from jaxbody.measurements.names import MEASUREMENT_NAMES, unit_of
from jaxbody.measurements.real_people import statistics_of
from jaxbody.model.imputer import Imputer

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
from derive_real_people import read_table  # noqa: E402 (a sibling tool)

SEXES = ("female", "male")
#: The value used before this tool chose it (set by hand above the farthest of all the release's people, 20.8 std):
#: the check half's reference column.
HAND_SET = 30.0
SUBSETS = 20  # random subsets of the values per sex in the check
#: Unit mistakes shown in the check: (what was typed, factor on the true value, which values it applies to).
MISTAKES = (("a length in cm", 0.1, "length"), ("a length in inches", 1 / 25.4, "length"),
            ("a length in m", 1e-3, "length"), ("the weight in lb", 2.20462, "weight"))


def imputer_of(rows: np.ndarray) -> Imputer:
    """The Imputer a model would ship for a table of these people ((n, 19) mm and kg)."""
    st = statistics_of(rows)
    return Imputer.from_statistics(st.mean, st.std, st.corr, st.n)


def distances(imputer: Imputer, rows: np.ndarray) -> np.ndarray:
    """(n,) Mahalanobis distances (std) of complete rows (n, 19): plausibility.distance, for many rows at once."""
    z = (np.asarray(rows, np.float64) - np.asarray(imputer.mean)) / np.asarray(imputer.std)
    corr = np.asarray(imputer.gram, np.float64)[:19, :19] / imputer.n
    return np.sqrt(np.maximum(np.einsum("ni,ni->n", z, np.linalg.solve(corr, z.T).T), 0.0))


def halves(table: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    order = rng.permutation(len(table))
    return table[order[: len(table) // 2]], table[order[len(table) // 2:]]


def out_of_sample(rows: np.ndarray, splits: int, rng: np.random.Generator) -> np.ndarray:
    """(2 * splits,) the farthest person of one random half of rows, judged by the other half's Imputer."""
    far = []
    for _ in range(splits):
        a, b = halves(rows, rng)
        far += [distances(imputer_of(a), b).max(), distances(imputer_of(b), a).max()]
    return np.asarray(far)


def choose(tables: dict[str, np.ndarray], seed: int, splits: int) -> dict:
    """The choice and its evidence: per sex the set and check halves and the set half's out-of-sample farthest."""
    rng = np.random.default_rng(seed)
    per_sex = {}
    for sex in SEXES:
        fit, check = halves(tables[sex], rng)
        per_sex[sex] = dict(set=fit, check=check, far=out_of_sample(fit, splits, rng))
    value = float(math.ceil(max(s["far"].max() for s in per_sex.values())))
    return dict(value=value, per_sex=per_sex)


def refused(imputer: Imputer, rows: np.ndarray) -> int:
    """How many requests of rows (n, 19; NaN not given) check_request refuses, each judged alone."""
    count = 0
    for row in rows:
        try:
            plausibility.check_request(imputer, row[None])
        except ValueError:
            count += 1
    return count


def check(sex: dict, value: float, rng: np.random.Generator) -> dict:
    """The chosen value (already in the file check_request reads) on the check half, by the set half's Imputer."""
    imputer, rows, st = imputer_of(sex["set"]), sex["check"], statistics_of(sex["set"])
    out = dict(n=len(rows), far=float(distances(imputer, rows).max()), refused=refused(imputer, rows))
    sub_far, sub_refused = 0.0, 0
    for _ in range(SUBSETS):
        given = rng.choice(19, rng.integers(2, 19), replace=False)
        sub = np.full_like(rows, np.nan)
        sub[:, given] = rows[:, given]
        sub_far = max(sub_far, max(plausibility.distance(imputer, r)[0] for r in sub))
        sub_refused += refused(imputer, sub)
    out.update(subset_far=sub_far, subset_refused=sub_refused)
    weight = MEASUREMENT_NAMES.index("weight")
    for what, factor, applies in MISTAKES:
        cols = [weight] if applies == "weight" else [j for j in range(19) if unit_of(MEASUREMENT_NAMES[j]) == "mm"]
        d, outside = [], []
        for j in cols:
            wrong = rows.copy()
            wrong[:, j] *= factor
            d.append(distances(imputer, wrong))
            outside.append((wrong[:, j] < st.low[j]) | (wrong[:, j] > st.high[j]))
        d, outside = np.concatenate(d), np.concatenate(outside)
        out[what] = dict(min=float(d.min()), chosen=float(np.mean(d > value)), hand=float(np.mean(d > HAND_SET)),
                         either=float(np.mean(outside | (d > value))))
    return out


def write_value(path, value: float, seed: int, splits: int, far: dict[str, float]) -> None:
    """Write the choice where plausibility reads it, and read it back as a request check will."""
    record = {"refuse_distance": value, "chosen_on_seed": seed, "splits": splits,
              "farthest_out_of_sample": far,
              "generated_by": "python tools/derive_refuse_distance.py (docs/refuse_distance.md)"}
    atomic_write_bytes(path, (json.dumps(record, indent=1, allow_nan=False) + "\n").encode())
    if plausibility.read_refuse_distance(path) != value:
        raise SystemExit(f"{path} does not read back as written")


def _write_doc(path: Path, args, chosen: dict, checked: dict, seconds: float) -> None:
    value = chosen["value"]
    lines = [
        "# The refusal distance of requests", "",
        f"Generated by `python tools/derive_refuse_distance.py --seed {args.seed} --splits {args.splits}` (one run, "
        f"{seconds:.0f} s on this {os.cpu_count()}-core CPU). People: the SPRING release's CAESAR-derived tables "
        "(`../shared/spring`), each sex's split in two seeded halves: the value is chosen on the set half and "
        "checked on the other. The shipped models' Imputers are built from all of each table (so from both halves): "
        "the check is of the rule, on people the choice never saw, not of the shipped Imputer on unseen people.", "",
        f"**Chosen and used: REFUSE_DISTANCE = {value:g} std** (`jaxbody/measurements/refuse_distance.json`, written "
        "by this run and read by `jaxbody.measurements.plausibility`): the farthest person of a random quarter of "
        f"the set half judged by the other quarter's Imputer, over {args.splits} such splits of each sex, rounded "
        f"up (the value before this tool: {HAND_SET:g}, set by hand).", "",
        "## Set half: people judged by an Imputer that never saw them", "",
        "| sex | people | splits | farthest, per split: median | largest (the choice) |", "|---|---|---|---|---|"]
    for sex in SEXES:
        s = chosen["per_sex"][sex]
        lines.append(f"| {sex} | {len(s['set'])} | {args.splits} x 2 | {np.median(s['far']):.1f} | "
                     f"{s['far'].max():.1f} |")
    lines += ["", "## Check half: the set half's Imputer judges people the choice never saw", "",
              "The whole request check (`check_request`: distance, body mass index, geometry), each person alone, "
              f"all 19 given and {SUBSETS} random subsets of 2 to 18 values a sex (each subset for every person of "
              "the half).",
              "", "| sex | people | farthest, all 19 (std) | refused, all 19 | farthest, subsets | refused, subsets |",
              "|---|---|---|---|---|---|"]
    for sex in SEXES:
        c = checked[sex]
        lines.append(f"| {sex} | {c['n']} | {c['far']:.1f} | {c['refused']} | {c['subset_far']:.1f} | "
                     f"{c['subset_refused']} of {c['n'] * SUBSETS} |")
    total = sum(checked[s]["refused"] + checked[s]["subset_refused"] for s in SEXES)
    margin = value / max(checked[s]["far"] for s in SEXES)
    lines += ["", (f"Every person of the check half accepted (all 19 and every subset): the chosen distance lies "
                   f"{margin:.2f}x beyond the farthest of them." if total == 0 else
                   f"**{total} requests of the check half refused**: the rule does not hold on people it was not "
                   "set on."), "",
              "## What the distance refuses", "",
              "The check half's people, all 19 given, one value typed in the wrong unit (each length in turn, or the "
              "weight): the share the distance alone refuses, at the chosen value and at the former hand-set one; "
              "and with a model's plausible range of each value as well (the set half's extremes widened as "
              "`jaxbody.measurements.real_people` widens the shipped ones), which a model checks first. A mistake "
              "neither refuses is answered with a warning when its combination is rarer than "
              f"{plausibility.WARN_SHARE:g} of a Gaussian population.", "",
              f"| sex | typed | nearest (std) | refused at {value:g} | at {HAND_SET:g} | "
              f"at {value:g} or by the range |",
              "|---|---|---|---|---|---|"]
    for sex in SEXES:
        for what, _, _ in MISTAKES:
            m = checked[sex][what]
            lines.append(f"| {sex} | {what} | {m['min']:.1f} | {100 * m['chosen']:.0f} % | {100 * m['hand']:.0f} % | "
                         f"{100 * m['either']:.0f} % |")
    path.write_text("\n".join(lines) + "\n")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--splits", type=int, default=100)
    ap.add_argument("--spring-dir", default=str(ROOT.parent / "shared" / "spring"))
    ap.add_argument("--out", default=str(plausibility.REFUSE_FILE))
    ap.add_argument("--doc", default=str(ROOT / "docs" / "refuse_distance.md"))
    args = ap.parse_args(argv)
    spring = Path(args.spring_dir)
    if not spring.is_dir():
        raise SystemExit(f"{spring} is not a directory: the real people's tables are needed (--spring-dir)")
    t0 = time.perf_counter()
    tables = {sex: read_table(spring / f"{sex}_measurements.csv") for sex in SEXES}
    chosen = choose(tables, args.seed, args.splits)
    far = {sex: round(float(chosen["per_sex"][sex]["far"].max()), 2) for sex in SEXES}
    write_value(args.out, chosen["value"], args.seed, args.splits, far)  # first: the check reads it as a user would
    shipped = plausibility.REFUSE_FILE
    plausibility.REFUSE_FILE = Path(args.out)  # the check reads what was written (--out may be elsewhere)
    plausibility._refuse_distance.cache_clear()
    try:
        rng = np.random.default_rng(args.seed + 1)
        checked = {sex: check(chosen["per_sex"][sex], chosen["value"], rng) for sex in SEXES}
    finally:
        plausibility.REFUSE_FILE = shipped
        plausibility._refuse_distance.cache_clear()
    _write_doc(Path(args.doc), args, chosen, checked, time.perf_counter() - t0)
    print(f"REFUSE_DISTANCE = {chosen['value']:g} std -> {args.out}, {args.doc}")
    refused = {sex: c["refused"] + c["subset_refused"] for sex, c in checked.items()}
    if any(refused.values()):
        raise SystemExit(f"the check failed: requests of people the choice never saw were refused {refused} "
                         f"({args.doc})")


if __name__ == "__main__":
    main()
