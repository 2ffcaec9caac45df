"""A request made ready to answer: the one path every entry point takes before a body is built.

The API (:func:`jaxbody.online.reshape.reshape`), the command line, the app and
the batch runner all ask the same questions in the same order:

1. types and shapes (:func:`jaxbody.measurements.request.request_rows`; the
   command line and the app first turn ``height=165cm`` into mm and kg with
   :func:`jaxbody.measurements.units.parse_assignments`);
2. each given value against the model's plausible range (with a unit hint);
3. the given values jointly (:mod:`jaxbody.measurements.plausibility`): an
   impossible combination refused, a far-fetched one answered with a warning;
4. the missing values imputed by the model's Imputer (MICE), each imputed
   value checked against the plausible range.

:func:`prepare` returns the filled rows and what was said about them; the
body built from them is judged once more by :func:`check_answer` (the values
the body itself measures, given and imputed together), so no request yields a
body outside the refusal limits.
"""

from __future__ import annotations

import equinox as eqx
import numpy as np
from jaxtyping import Bool, Float

from jaxbody.measurements.names import MEASUREMENT_NAMES, unit_of
from jaxbody.measurements.plausibility import check_imputed, check_request
from jaxbody.measurements.request import request_rows
from jaxbody.measurements.units import check_plausible
from jaxbody.model.body_model import BodyModel

__all__ = ["Prepared", "prepare", "check_answer", "NOTHING_GIVEN"]

NOTHING_GIVEN = "no measurements given: this is the population's typical body"


class Prepared(eqx.Module):
    """A checked, filled request.

    rows: (n, 19) mm and kg, the given values and the imputed ones; given: (n, 19) which were given;
    spread: (n, 19) the imputed values' multiple-imputation spread (with draws), else None;
    batch: whether it was asked as a batch; warnings: what the joint check had to say.
    """

    rows: Float[np.ndarray, "n 19"]
    given: Bool[np.ndarray, "n 19"]
    spread: Float[np.ndarray, "n 19"] | None
    batch: bool = eqx.field(static=True)
    warnings: tuple[str, ...] = eqx.field(static=True)


def prepare(model: BodyModel, measurements, *, impute: bool = True, draws: int | None = None) -> Prepared:
    """Check a request (``{name: value}`` or ``{name: array}``, mm and kg) and fill in what is missing.

    Raises:
        TypeError, ValueError: a malformed request, a value outside the plausible
            range (with a unit hint), an impossible combination, impute=False with
            values missing, or imputed values no body has.
    """
    rows, batch = request_rows(measurements)
    given = ~np.isnan(rows)
    low, high, what = model.plausible_range
    # A request gives a column for every row or for none (request_rows): a batch's messages name their row.
    check_plausible({k: rows[:, i] if batch else rows[0, i] for i, k in enumerate(MEASUREMENT_NAMES)
                     if given[:, i].any()}, low, high, what=what)
    warnings = check_request(model.imputer, rows)
    if not given.any():
        warnings.append(NOTHING_GIVEN)
    spread = None
    if not given.all():
        if not impute:
            missing = [MEASUREMENT_NAMES[i] for i in np.nonzero(~given.all(0))[0]]
            raise ValueError(f"impute=False needs all 19 measurements; missing {missing}")
        imputed = model.imputer.impute(rows, check=False, draws=draws)  # checked above, with the model's own range
        rows, spread = imputed.values, imputed.spread
        check_imputed(rows, given)
        check_answer(model, rows[~given.all(1)])  # the filled-in person as a whole (the app and impute use it)
        bad = ~given & ((rows < low) | (rows > high))
        if bad.any():
            r, i = (int(a[0]) for a in np.nonzero(bad))
            unit = unit_of(MEASUREMENT_NAMES[i])
            raise ValueError(f"{f'request {r}: ' if len(rows) > 1 else ''}the given values make "
                             f"{MEASUREMENT_NAMES[i]} about {rows[r, i]:.0f} {unit} (imputed), outside the plausible "
                             f"range {low[i]:.0f} to {high[i]:.0f} ({what}): check the given values")
    return Prepared(rows, given, spread, batch, tuple(warnings))


def check_answer(model: BodyModel, measured: Float[np.ndarray, "n 19"]) -> None:
    """Refuse bodies that no person could have, judged on what they measure (all 19, given and imputed).

    The request's own check sees only the given values: a lone weight of 3 kg
    is no combination at all, but its body (imputed from it) is a body mass
    index of 1. Raises ValueError naming the request and the values.
    """
    try:
        check_request(model.imputer, measured)
    except ValueError as e:
        raise ValueError(f"the body these values make is not a human body: {e}. Give more of the measurements, "
                         "or values nearer each other's") from None
