"""A table of people checked before it runs: every row a model would refuse, and one message that says so.

A batch of thousands of rows should not start workers to learn, row by row,
that the table is in centimetres: each row is checked here first, against
its sex's model (the plausible range, the geometry rules), and the refused
rows are named in one message with, where most of them look like another
unit, which unit and how to say it.
"""

from __future__ import annotations

import re

import numpy as np

from jaxbody.measurements.names import MEASUREMENT_NAMES
from jaxbody.measurements.table import PeopleTable

__all__ = ["check_table", "refused_rows_message", "MAX_LISTED"]

MAX_LISTED = 10  # refused rows a message lists


def check_table(table: PeopleTable, models: dict) -> dict[int, str]:
    """Each row a model would refuse, checked before any worker starts: {row index: why}.

    models: {sex: BodyModel} for every sex the rows need. The rules run on the whole table at once; only the
    rows they flag are checked again one by one, for the message (a table of 100 000 rows is one pass).
    """
    from jaxbody.measurements.plausibility import BELOW, check_geometry
    from jaxbody.measurements.units import check_plausible

    rows = np.asarray(table.rows, np.float64).reshape(len(table.rows), len(MEASUREMENT_NAMES))
    sexes = np.asarray(table.sexes if table.sexes else [next(iter(models))] * len(rows))
    flagged = np.zeros(len(rows), bool)
    for sex in np.unique(sexes):
        low, high, _ = models[str(sex)].plausible_range
        r = rows[sexes == sex]
        with np.errstate(invalid="ignore"):  # NaN (not given) compares False
            out = ~np.isnan(r) & (~np.isfinite(r) | (r <= 0) | (r < np.asarray(low)) | (r > np.asarray(high)))
            conflict = np.zeros(len(r), bool)
            for a, b, _ in BELOW:
                conflict |= r[:, MEASUREMENT_NAMES.index(a)] >= r[:, MEASUREMENT_NAMES.index(b)]
        flagged[sexes == sex] = out.any(1) | conflict
    bad = {}
    for i in np.flatnonzero(flagged).tolist():
        model = models[str(sexes[i])]
        low, high, what = model.plausible_range
        try:
            check_plausible({k: float(v) for k, v in zip(MEASUREMENT_NAMES, rows[i]) if v == v}, low, high, what=what)
            check_geometry(rows[i][None])
        except ValueError as e:
            bad[i] = str(e)
    return bad


def refused_rows_message(table: PeopleTable, bad: dict[int, str], source: str) -> str:
    """One message naming the refused rows (the first MAX_LISTED) and, where most look like another unit, which."""
    hints = {}
    for why in bad.values():
        if m := re.search(r"\(is it in ([a-z ]+)\?", why):
            hints[m.group(1)] = hints.get(m.group(1), 0) + 1
    hint = ""
    if hints:
        unit, count = max(hints.items(), key=lambda t: t[1])
        if count >= max(2, len(bad) // 2):
            short = {"inches": "in"}.get(unit, unit)
            hint = (f". Most of them look like {unit}: name the unit in the columns (height_{short}, "
                    f"'chest ({short})') or give --units {short}")
    listed = "; ".join(f"row {i + 1} ({table.ids[i]}): {why}" for i, why in list(bad.items())[:MAX_LISTED])
    return (f"{source}: {len(bad)} of {len(table.ids)} rows refused: {listed}"
            + ("; ..." if len(bad) > MAX_LISTED else "") + hint)
