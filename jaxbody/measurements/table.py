"""Tables of people as people keep them: units in the column names, common aliases, a sex column.

A tailor's or a survey's table is rarely in jaxbody's names and units. A
column is read as ``NAME``, ``NAME_UNIT`` or ``NAME (UNIT)`` (any case, '-' or
' ' for '_'): ``height_cm``, ``Weight (lb)``, ``waist_in``; NAME a measurement
name or one of ALIASES (``waist`` is the natural waist, ``hip`` the maximum
hip, ``inseam`` the crotch height down the leg: crotch_knee_floor, ...), UNIT
one of :data:`jaxbody.measurements.units.LENGTH_UNITS` for lengths or
``WEIGHT_UNITS`` for the weight. A column with no unit takes the table's
(``units=``: mm and kg unless told). ``id`` names each row's outputs; ``sex``
(female/male, f/m, woman/man) picks each row's model. What was read as what is
kept (``PeopleTable.columns``), so a caller can say it.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path
from typing import NamedTuple

import numpy as np

from jaxbody.measurements.names import MEASUREMENT_NAMES, canonical_name, measurement_name
from jaxbody.measurements.units import LENGTH_UNITS, WEIGHT_UNITS

__all__ = ["PeopleTable", "read_people_table", "ALIASES", "SEX_VALUES"]

#: Names a table may use for a measurement, beside jaxbody's own.
ALIASES = {
    "waist": "natural_waist", "waist_girth": "natural_waist", "natural_waist_girth": "natural_waist",
    "hip": "maximum_hip", "hips": "maximum_hip", "hip_girth": "maximum_hip",
    "bust": "chest", "chest_girth": "chest", "bust_girth": "chest",
    "inseam": "crotch_knee_floor", "inside_leg": "crotch_knee_floor",
    "stature": "height", "body_height": "height", "mass": "weight", "body_mass": "weight",
    "neck_girth": "neck", "thigh": "maximum_thigh", "thigh_girth": "maximum_thigh", "knee_girth": "knee",
    "wrist_girth": "wrist", "upper_arm_girth": "upper_arm", "bicep": "upper_arm", "biceps": "upper_arm",
    "rise": "natural_waist_rise",
}
SEX_VALUES = {"female": "female", "f": "female", "woman": "female", "w": "female",
              "male": "male", "m": "male", "man": "male"}
_BRACKET = re.compile(r"^(.*?)\s*[(\[]\s*([a-z]+)\s*[)\]]$")
_UNIT_WORDS = {"inch": "in", "inches": "in", "lbs": "lb", "pounds": "lb", "kgs": "kg"}


class PeopleTable(NamedTuple):
    """A table of people read into jaxbody's names and units.

    Attributes:
        ids: (n,) each row's id (its outputs' file name).
        sexes: (n,) each row's sex, or None where the table has no ``sex`` column.
        rows: (n, 19) float64 in mm and kg, MEASUREMENT_NAMES order, NaN where a row gives nothing.
        columns: {column as written: (measurement name, the unit it was read in)}.
    """

    ids: tuple[str, ...]
    sexes: tuple[str, ...] | None
    rows: np.ndarray
    columns: dict[str, tuple[str, str]]


def _unit(word: str, column: str, name: str) -> str:
    unit = _UNIT_WORDS.get(word, word)
    allowed = WEIGHT_UNITS if name == "weight" else LENGTH_UNITS
    if unit not in allowed:
        raise ValueError(f"column {column!r}: {word!r} is not a unit of {name} (use one of {', '.join(allowed)})")
    return unit


def _column(column: str, lengths: str, weight: str) -> tuple[str, str]:
    """(measurement name, unit) a column header means."""
    text = column.strip().lower()
    unit = None
    if m := _BRACKET.match(text):
        text, unit = m.group(1), m.group(2)
    key = canonical_name(text)
    if key not in MEASUREMENT_NAMES and key not in ALIASES and unit is None and "_" in key:
        stem, _, last = key.rpartition("_")
        if last in LENGTH_UNITS or last in WEIGHT_UNITS or last in _UNIT_WORDS:
            key, unit = stem, last
    name = ALIASES.get(key) or measurement_name(key)  # raises naming the closest real name
    if unit is None:
        return name, weight if name == "weight" else lengths
    return name, _unit(unit, column, name)


def _records(path: Path) -> list[dict]:
    if path.suffix.lower() == ".parquet":
        try:
            import pyarrow.parquet as pq
        except ImportError as e:
            raise ImportError("reading Parquet needs pyarrow (pip install pyarrow); or save the table as CSV") from e
        return pq.read_table(path).to_pylist()
    with open(path, newline="", errors="replace") as fh:
        return list(csv.DictReader(fh))


def read_people_table(path: str | Path, *, units: tuple[str, ...] = ()) -> PeopleTable:
    """Read a CSV or Parquet table of people (see the module docstring for its columns).

    Args:
        path: the table.
        units: the units of columns that name none: a length unit (mm, cm, m, in) and/or a weight
            unit (kg, lb); mm and kg when not given.

    Raises:
        FileNotFoundError: no such file.
        ValueError: no rows; a column that is no measurement (with the closest name), two columns of one
            measurement, a unit that does not fit its measurement, a cell that is not a number, an id that cannot
            name a file or repeats, a sex that is neither female nor male.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no table at {path}")
    lengths, weight = "mm", "kg"
    for u in units:
        u = _UNIT_WORDS.get(str(u).lower(), str(u).lower())
        if u in LENGTH_UNITS:
            lengths = u
        elif u in WEIGHT_UNITS:
            weight = u
        else:
            raise ValueError(f"--units {u!r}: use a length unit ({', '.join(LENGTH_UNITS)}) and/or a weight unit "
                             f"({', '.join(WEIGHT_UNITS)})")
    records = _records(path)
    if not records:
        raise ValueError(f"{path} has no rows")
    header = list(records[0])
    columns, special = {}, {}
    for col in header:
        key = canonical_name(str(col))
        if key in ("id", "sex"):
            special[key] = col
            continue
        try:
            columns[col] = _column(str(col), lengths, weight)
        except ValueError as e:
            raise ValueError(f"{path}: {e}; columns are 'id', 'sex' and measurement names (or aliases: "
                             f"{', '.join(sorted(ALIASES))}), with a unit as in height_cm or 'weight (lb)'") from None
    seen = {}
    for col, (name, _) in columns.items():
        if name in seen:
            raise ValueError(f"{path}: columns {seen[name]!r} and {col!r} both give {name}: keep one")
        seen[name] = col
    factor = {col: (WEIGHT_UNITS if name == "weight" else LENGTH_UNITS)[unit] for col, (name, unit) in columns.items()}
    rows = np.full((len(records), len(MEASUREMENT_NAMES)), np.nan)
    ids, sexes = [], []
    for i, rec in enumerate(records):
        ident = str(rec.get(special.get("id")) or f"row-{i + 1:06d}").strip()
        if not ident.replace("-", "").replace("_", "").replace(".", "").isalnum():
            raise ValueError(f"{path}: row {i + 1}'s id {ident!r} cannot name a file (letters, digits, - _ .)")
        ids.append(ident)
        if "sex" in special:
            said = str(rec.get(special["sex"]) or "").strip().lower()
            if said not in SEX_VALUES:
                raise ValueError(f"{path}: row {i + 1} ({ident}): sex {said!r} is neither female nor male "
                                 f"(use one of {', '.join(SEX_VALUES)})")
            sexes.append(SEX_VALUES[said])
        for col, (name, _) in columns.items():
            v = rec.get(col)
            if v is None or str(v).strip() == "":
                continue
            try:
                value = float(v)
            except (TypeError, ValueError):
                raise ValueError(f"{path}: row {i + 1} ({ident}), {col} = {v!r} is not a number") from None
            if not np.isfinite(value):
                raise ValueError(f"{path}: row {i + 1} ({ident}), {col} = {v!r} is not a finite number: leave the "
                                 "cell empty to have it imputed")
            rows[i, MEASUREMENT_NAMES.index(name)] = value * factor[col]
    if len(set(ids)) != len(ids):
        raise ValueError(f"{path}: ids repeat: their outputs would overwrite each other")
    return PeopleTable(tuple(ids), tuple(sexes) if "sex" in special else None, rows, columns)
