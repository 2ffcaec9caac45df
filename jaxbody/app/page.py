"""The app's page text: slider units, the values table, messages, and user text made safe to show.

Every text that reaches the page is viser Markdown, which renders HTML too;
anything a user typed is passed through :func:`escape` first, so ``<b>`` or a
``[link](...)`` typed into the input box shows as the characters typed.
"""

from __future__ import annotations

import html
import re

import numpy as np

from jaxbody.measurements.names import DISPLAY_NAMES, MEASUREMENT_NAMES

__all__ = ["slider_units", "values_table", "escape", "warning_text", "MAX_INPUT_CHARS"]

MAX_INPUT_CHARS = 1000  # of the input box: 19 measurements with units take under 500
_MARKDOWN = re.compile(r"([\\`*_{}\[\]()#|~])")  # the punctuation that starts Markdown inline syntax


def slider_units(name: str) -> tuple[str, float]:
    """(unit label, factor from the API's mm/kg to the slider's unit)."""
    return ("kg", 1.0) if name == "weight" else ("cm", 0.1)


def escape(text: str) -> str:
    """``text`` as Markdown that shows exactly those characters: HTML escaped, Markdown punctuation quoted."""
    # Markdown first, then HTML: an entity such as &lt; must keep its characters unquoted.
    return html.escape(_MARKDOWN.sub(r"\\\1", str(text)), quote=False)


def values_table(values: np.ndarray, locked: np.ndarray, spread: np.ndarray | None, measured: np.ndarray) -> str:
    """The requested (locked marked, imputation spread) and measured values of the 19, as a Markdown table."""
    rows = ["| measurement | requested | on the mesh |", "|---|---|---|"]
    for i, name in enumerate(MEASUREMENT_NAMES):
        unit, f = slider_units(name)
        req = f"{values[i] * f:.1f}" + (" (locked)" if locked[i] else "")
        if spread is not None and spread[i] > 0:
            req += f" ± {spread[i] * f:.1f}"
        rows.append(f"| {DISPLAY_NAMES[name]} ({unit}) | {req} | {measured[i] * f:.1f} |")
    return "\n".join(rows)


def sheet_table(extended: dict[str, float]) -> str:
    """The extended sheet (:mod:`jaxbody.measurements.sheet`) of the body on the page, as a Markdown table (cm)."""
    from jaxbody.measurements.sheet import EXTENDED

    rows = ["| measurement (ISO 8559-1) | on the mesh (cm) |", "|---|---|"]
    rows += [f"| {EXTENDED[k][1].capitalize()} | {v / 10:.1f} |" for k, v in extended.items()]
    return "\n".join(rows)


def warning_text(warnings: list[str]) -> str:
    return "".join(f"**Warning:** {escape(w)}. The body is an extrapolation.\n\n" for w in warnings)
