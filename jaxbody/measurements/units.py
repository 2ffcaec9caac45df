"""Values with units at the command line, and plausibility checks of measurements.

The Python API takes mm and kg. The CLI takes ``NAME=VALUE[UNIT]`` with units
mm, cm, m, in (lengths) and kg, lb (weight), and converts. Names are read as the
API reads them (any case, '-' for '_': :func:`jaxbody.measurements.names.measurement_name`);
a value must be a finite number (not inf, infinity or nan, nor one that overflows).
"""

from __future__ import annotations

import re

import numpy as np

from jaxbody.measurements.names import MEASUREMENT_NAMES, measurement_name, unit_of

__all__ = ["parse_assignments", "check_plausible", "LENGTH_UNITS", "WEIGHT_UNITS"]

LENGTH_UNITS = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}
WEIGHT_UNITS = {"kg": 1.0, "lb": 0.45359237}
# Matched on the lower-cased item. The value is a decimal number or a signed inf / infinity / nan, read whole so
# that "infinitycm" is the value "infinity" and the unit "cm", not "inf" and a unit "initycm".
_PAIR = re.compile(r"^([a-z_ -]+)=([-+]?(?:infinity|inf|nan)|[-+0-9.e]+)([a-z]*)$")


def parse_assignments(items: list[str]) -> dict[str, float]:
    """['height=170cm', 'weight=65kg', 'chest=36in'] -> {'height': 1700.0, 'weight': 65.0, 'chest': 914.4}."""
    out: dict[str, float] = {}
    for item in items:
        m = _PAIR.match(item.strip().lower())
        if not m:
            raise ValueError(f"cannot read {item!r}: write NAME=VALUE with a unit, e.g. height=170cm or weight=65kg")
        spelt, value, unit = m.groups()
        name = measurement_name(spelt)
        table = WEIGHT_UNITS if name == "weight" else LENGTH_UNITS
        example = f"{name}=65kg" if name == "weight" else f"{name}=170cm"
        if name in out:
            raise ValueError(f"{name} is given twice")
        number = _finite(item, value, example)  # before the unit: "infcm" is an infinite number, not a unit "infcm"
        if unit == "":
            raise ValueError(f"{item!r} has no unit: add one of {', '.join(table)} (e.g. {example})")
        if unit not in table:
            kind = "weight" if name == "weight" else "length"
            raise ValueError(f"{item!r}: {unit!r} is not a {kind} unit; use one of {', '.join(table)} (e.g. {example})")
        out[name] = number * table[unit]
    return out


def _finite(item: str, value: str, example: str) -> float:
    """The number a value's text writes, or a ValueError: not a number, or not a finite one (inf, nan, 1e400)."""
    try:
        number = float(value)
    except ValueError:
        raise ValueError(f"{item!r}: {value!r} is not a number (e.g. {example})") from None
    if not np.isfinite(number):
        raise ValueError(f"{item!r}: {value!r} is not a finite number: give a measurement such as {example}")
    return number


def check_plausible(values: dict, low, high, *, what: str = "the model's plausible range") -> None:
    """Reject unknown names, NaN/inf, values that are not positive and values outside [low, high].

    values: {name: value} or {name: array of values}; the first bad value is reported.
    low, high: (19,) the plausible range of each measurement (mm, kg); ``what``
    says where it comes from, in the message.
    """
    for spelt, vals in values.items():
        name = measurement_name(spelt)
        vals = np.atleast_1d(np.asarray(vals, np.float64))
        i = MEASUREMENT_NAMES.index(name)
        lo, hi = float(low[i]), float(high[i])
        bad = ~np.isfinite(vals) | (vals <= 0) | (vals < lo) | (vals > hi)
        if not bad.any():
            continue
        row = int(np.argmax(bad))
        v = float(vals[row])
        where = f"request {row}: " if np.ndim(values[spelt]) else ""  # a batch's message names its row
        if not np.isfinite(v):
            raise ValueError(f"{where}{name} = {v} is not a number: give a finite value (mm, or kg for weight)")
        unit = unit_of(name)
        if v <= 0:
            raise ValueError(f"{where}{name} = {v:g} {unit}: a body's measurements are positive")
        hint = ""
        for factor, unit_name in ((10, "cm"), (1000, "m"), (25.4, "inches"), (0.1, "tenths of a mm")):
            if name != "weight" and lo <= v * factor <= hi:
                hint = f" (is it in {unit_name}? {v} {unit_name} is {v * factor:.0f} mm)"
                break
        if name == "weight" and lo <= v * 0.45359237 <= hi:
            hint = f" (is it in lb? {v} lb is {v * 0.45359237:.1f} kg)"
        raise ValueError(
            f"{where}{name} = {v:g} {unit} is outside the plausible range {lo:.0f} to {hi:.0f} {unit} "
            f"({what}){hint}"
        )
