"""A table checked at once (jaxbody.online.table_check) refuses exactly the rows a row-by-row check refuses."""

from types import SimpleNamespace

import numpy as np

from jaxbody.measurements.names import MEASUREMENT_NAMES
from jaxbody.measurements.plausibility import check_geometry
from jaxbody.measurements.table import PeopleTable
from jaxbody.measurements.units import check_plausible
from jaxbody.online.table_check import check_table


def _row_by_row(table, models):
    """The rule the vectorized check must keep: each row through the checks a single request meets."""
    bad = {}
    for i, row in enumerate(table.rows):
        low, high, what = models[table.sexes[i] if table.sexes else next(iter(models))].plausible_range
        try:
            check_plausible({k: float(v) for k, v in zip(MEASUREMENT_NAMES, row) if v == v}, low, high, what=what)
            check_geometry(row[None])
        except ValueError as e:
            bad[i] = str(e)
    return bad


def test_the_table_check_refuses_what_a_row_by_row_check_refuses():
    rng = np.random.default_rng(3)
    mean = {"female": np.r_[65.0, 1630.0, np.full(17, 600.0)], "male": np.r_[80.0, 1750.0, np.full(17, 650.0)]}
    models = {sex: SimpleNamespace(plausible_range=(m * 0.3, m * 2.5, f"the {sex} range")) for sex, m in mean.items()}
    sexes = tuple(rng.choice(["female", "male"], 300).tolist())
    rows = np.stack([mean[s] * rng.uniform(0.8, 1.2, 19) for s in sexes])
    # Ordinary rows keep the geometry rules: crotch < waist to floor < height, seat < height, thigh < hip.
    for name, scale in (("crotch_knee_floor", 0.45), ("outer_natural_waist_to_floor", 0.6),
                        ("neck_to_gluteal_hip", 0.4), ("maximum_thigh", 0.35), ("maximum_hip", 0.6)):
        rows[:, MEASUREMENT_NAMES.index(name)] = rows[:, 1] * scale
    rows[rng.random(rows.shape) < 0.3] = np.nan  # not given
    rows[:, 1] = np.where(np.isnan(rows[:, 1]), 1650.0, rows[:, 1])
    rows[10, 1] /= 10  # a height in cm
    rows[11, 0] = -3.0
    rows[12, 3] = np.inf
    crotch = MEASUREMENT_NAMES.index("crotch_knee_floor")
    waist = MEASUREMENT_NAMES.index("outer_natural_waist_to_floor")
    rows[13, [1, waist, crotch]] = 1650.0, 1000.0, 1100.0  # crotch above the waist
    rows[14, [1, waist, crotch]] = 1650.0, np.nan, 1100.0  # the pair not given: no conflict
    rows[15] = np.nan  # a row giving nothing
    table = PeopleTable(ids=tuple(f"p{i}" for i in range(len(rows))), sexes=sexes, rows=rows, columns={})
    got = check_table(table, models)
    assert got == _row_by_row(table, models)
    assert {10, 11, 12, 13} <= set(got) and 14 not in got and 15 not in got
    unisex = table._replace(sexes=None)  # no sex column: the first model for every row
    assert check_table(unisex, {"female": models["female"]}) == _row_by_row(unisex, {"female": models["female"]})
