"""A measurement request as the Python API takes it, checked for type and shape before any number is used.

``{name: value}`` for one person, ``{name: 1-D array}`` of equal lengths for a
batch, in mm and kg. Everything else (a list of pairs, a string, a complex or
boolean value, a nested dict, a 2-D array, an empty list) is refused here with
a TypeError or ValueError that says what was given and what to give instead,
so that no numpy or JAX message about broadcasting or casting reaches a user.
Whether the numbers are a human body is :mod:`jaxbody.measurements.plausibility`'s
question, asked after this one.
"""

from __future__ import annotations

import numbers
from typing import Mapping

import numpy as np

from jaxbody.measurements.names import MEASUREMENT_NAMES, N_MEASUREMENTS, measurement_name

__all__ = ["request_rows", "query_rows", "check_name", "MAX_BATCH"]

MAX_BATCH = 10_000_000  # people in one request: their (n, 19) rows alone are 1.5 GB of float64
_EXAMPLE = "e.g. {'height': 1650, 'weight': 60} (mm, kg)"


def check_name(name) -> str:
    """The measurement a name means, as the CLI reads it ('Height', 'belly-button waist': any case, '-' or ' ' for
    '_'), or a ValueError that suggests the closest known one."""
    if not isinstance(name, str):
        raise TypeError(f"measurement names are strings, got {name!r} ({type(name).__name__})")
    return measurement_name(name)


def _shown(value) -> str:
    """A value as a message may quote it: at most 20 characters (a 400-digit integer is not worth printing)."""
    try:
        text = repr(value)
    except ValueError:  # an int beyond Python's 4300-digit printing limit
        return f"a {type(value).__name__} too long to print"
    return text if len(text) <= 20 else f"{text[:12]}...({len(text)} characters)"


def _not_finite(name: str, value) -> ValueError:
    return ValueError(f"{name} = {_shown(value)} is not a finite number (too large for a float): give a value in "
                      "mm, or kg for weight")


def _real_objects(name: str, array: np.ndarray) -> np.ndarray | None:
    """An object array of real numbers (Python ints beyond int64, Fractions) as float64, or None if it holds others.

    Raises:
        ValueError: one of them overflows a float (10**400).
    """
    items = array.ravel()
    if not all(isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_)) for x in items):
        return None
    out = np.empty(len(items))
    for i, x in enumerate(items):
        try:
            out[i] = float(x)
        except OverflowError:
            raise _not_finite(name, x) from None
    return out.reshape(array.shape)


def _column(name: str, value) -> tuple[np.ndarray, bool]:
    """One value or a 1-D batch of values as float64, and whether it was a batch."""
    if isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} = {value!r} is a boolean, not a measurement: give a number (mm, or kg for weight)")
    if isinstance(value, numbers.Real):
        try:
            return np.array([float(value)]), False
        except OverflowError:  # a Python int or Fraction beyond float64 (10**400): not a number jaxbody can use
            raise _not_finite(name, value) from None
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} = {value!r} is a string: the API takes numbers in mm and kg; for text with units "
                        "use jaxbody.measurements.units.parse_assignments(['height=165cm'])")
    if isinstance(value, numbers.Complex):
        raise TypeError(f"{name} = {value!r} is a complex number: give a real number (mm, or kg for weight)")
    if isinstance(value, Mapping):
        raise TypeError(f"{name} is a {type(value).__name__}: give a number, or a 1-D list or array of numbers "
                        "for a batch")
    try:
        array = np.asarray(value)
    except (ValueError, TypeError) as e:  # ragged nesting
        raise ValueError(f"{name} cannot be read as numbers ({e}): give a number or a 1-D list of numbers") from None
    if array.dtype.kind == "O":  # numpy keeps ints beyond 64 bits as objects; they are numbers, or too large ones
        real = _real_objects(name, array)
        array = array if real is None else real
    if array.dtype.kind not in "iuf":
        what = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "bytes"}.get(
            array.dtype.kind, "values that are not all numbers")
        raise TypeError(f"{name} holds {what}: give a number, or a 1-D list or array of numbers (mm, kg)")
    if array.ndim == 0:
        return array.astype(np.float64).reshape(1), False
    if array.ndim != 1:
        raise ValueError(f"{name} has shape {array.shape}: a batch is one 1-D list or array per measurement")
    if len(array) == 0:
        raise ValueError(f"{name} is empty: a batch needs at least one person")
    return array.astype(np.float64), True


def request_rows(measurements) -> tuple[np.ndarray, bool]:
    """(n, 19) float64 rows of a request, NaN where not given, and whether it was a batch.

    Raises:
        TypeError: not a mapping of names to real numbers (or 1-D arrays of them).
        ValueError: an unknown name, one given twice (as 'height' and 'Height'),
            a NaN (leave the name out instead), a number too large for a float, a 2-D or empty array, batches of
            unequal lengths, more than MAX_BATCH people.
    """
    if not isinstance(measurements, Mapping):
        hint = " (a list of pairs: wrap it in dict(...))" if isinstance(measurements, (list, tuple)) else ""
        raise TypeError(f"measurements must be a dict {{name: value}}, got {type(measurements).__name__}{hint}; "
                        + _EXAMPLE)
    columns, spelt = {}, {}
    for k, v in measurements.items():
        name = check_name(k)
        if name in columns:  # two spellings of one name: which value was meant cannot be told
            raise ValueError(f"{name} is given twice (as {spelt[name]!r} and {k!r}): give each measurement once")
        columns[name], spelt[name] = _column(k, v), k
        nan = np.isnan(columns[name][0])
        if nan.any():  # NaN marks an unknown in an (m, 19) array, never in a request
            where = f"request {int(np.argmax(nan))}: " if columns[name][1] else ""
            raise ValueError(f"{where}{k} = nan: a value the request gives must be a number; leave {name} out to "
                             "have it imputed")
    lengths = sorted({len(a) for a, _ in columns.values()})
    if len(lengths) > 1:
        raise ValueError(f"batched measurements must have equal lengths, got {lengths}")
    n = lengths[0] if lengths else 1
    if n > MAX_BATCH:
        raise ValueError(f"a request of {n} people is more than {MAX_BATCH}: split it into smaller batches")
    rows = np.full((n, N_MEASUREMENTS), np.nan)
    for k, (a, _) in columns.items():
        rows[:, MEASUREMENT_NAMES.index(k)] = a
    return rows, any(b for _, b in columns.values())


def query_rows(known) -> tuple[np.ndarray, bool]:
    """The Imputer's queries: one person's dict as one row, or an (m, 19) array (NaN unknown); and whether a dict.

    Raises:
        TypeError, ValueError: as :func:`request_rows`; a dict of batches (the
            Imputer takes many people as an array); an array of another shape.
    """
    if isinstance(known, Mapping):
        rows, batch = request_rows(known)
        if batch:
            raise ValueError("impute takes one person as a dict of numbers; for many, pass an (m, 19) array with "
                             "NaN for the unknowns")
    else:
        try:
            rows = np.asarray(known, np.float64)
        except OverflowError:  # a Python int beyond float64 (10**400) in an object array or nested list
            raise ValueError("the queries hold a number that is not a finite number (too large for a float): "
                             "give values in mm, or kg for weight") from None
        except (TypeError, ValueError):
            raise TypeError(f"known must be a dict {{name: value}} or an (m, 19) array of numbers, got "
                            f"{type(known).__name__}") from None
        rows = rows[None] if rows.ndim == 1 else rows
        if rows.ndim != 2 or rows.shape[1] != N_MEASUREMENTS:
            raise ValueError(f"queries must have shape (m, 19) with NaN for unknowns, got {rows.shape}")
        if len(rows) > MAX_BATCH:
            raise ValueError(f"{len(rows)} queries is more than {MAX_BATCH}: split them into smaller batches")
    if np.isinf(rows).any():
        raise ValueError("inf is not a measurement: use NaN for unknown values")
    return rows, isinstance(known, Mapping)
