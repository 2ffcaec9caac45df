"""Tables of people as people keep them (jaxbody.measurements.table): units in names, aliases, a sex column."""

import numpy as np
import pytest

from jaxbody.measurements import MEASUREMENT_NAMES
from jaxbody.measurements.table import ALIASES, read_people_table

COL = {k: i for i, k in enumerate(MEASUREMENT_NAMES)}


def test_units_in_the_column_names_aliases_and_sex(tmp_path):
    path = tmp_path / "shop.csv"
    path.write_text("ID,Sex,Height (cm),weight_lb,Waist,hip_in,Inseam,Chest [inches],neck_m\n"
                    "anna,F,165,132,700,38,,36,0.33\nbob,man,180.5,180,,,800,,\n")
    t = read_people_table(path)
    assert t.ids == ("anna", "bob") and t.sexes == ("female", "male")
    np.testing.assert_allclose(t.rows[:, COL["height"]], [1650.0, 1805.0])
    np.testing.assert_allclose(t.rows[:, COL["weight"]], [132 * 0.45359237, 180 * 0.45359237])
    assert t.rows[0, COL["natural_waist"]] == 700.0 and np.isnan(t.rows[1, COL["natural_waist"]])
    assert t.rows[0, COL["maximum_hip"]] == pytest.approx(38 * 25.4)
    assert t.rows[0, COL["chest"]] == pytest.approx(36 * 25.4) and t.rows[0, COL["neck"]] == pytest.approx(330.0)
    assert t.rows[1, COL["crotch_knee_floor"]] == 800.0
    assert t.columns["Waist"] == ("natural_waist", "mm") and t.columns["Inseam"] == ("crotch_knee_floor", "mm")
    assert t.columns["weight_lb"] == ("weight", "lb") and t.columns["Height (cm)"] == ("height", "cm")
    # Every alias means a real measurement.
    assert set(ALIASES.values()) <= set(MEASUREMENT_NAMES)


def test_the_table_unit_applies_to_columns_that_name_none(tmp_path):
    path = tmp_path / "cm.csv"
    path.write_text("height,weight,chest_mm\n170,70,900\n")
    t = read_people_table(path, units=("cm", "lb"))
    assert t.sexes is None and t.ids == ("row-000001",)
    assert t.rows[0, COL["height"]] == 1700.0 and t.rows[0, COL["chest"]] == 900.0
    assert t.rows[0, COL["weight"]] == pytest.approx(70 * 0.45359237)
    with pytest.raises(ValueError, match="--units 'stone'"):
        read_people_table(path, units=("stone",))


@pytest.mark.parametrize("text, message", [
    ("id,hat\nx,3\n", "unknown measurement 'hat'"),
    ("Hieght\n1700\n", "did you mean 'height'"),
    ("height_kg\n3\n", "'kg' is not a unit of height"),
    ("weight (cm)\n3\n", "'cm' is not a unit of weight"),
    ("waist,natural_waist\n700,700\n", "columns 'waist' and 'natural_waist' both give natural_waist"),
    ("id,sex,height\nx,q,1700\n", "row 1 \\(x\\): sex 'q' is neither female nor male"),
    ("height\ninf\n", "not a finite number"),
    ("height\nabc\n", "height = 'abc' is not a number"),
    ("id,height\na,1700\na,1710\n", "ids repeat"),
    ("id,height\n../x,1700\n", "cannot name a file"),
    ("height\n", "no rows"),
])
def test_bad_tables_are_refused_saying_what_is_wrong(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        read_people_table(path)


def test_a_missing_table(tmp_path):
    with pytest.raises(FileNotFoundError, match="no table at"):
        read_people_table(tmp_path / "none.csv")
