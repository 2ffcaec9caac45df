"""A compact model file: the methods a user answers with, in float16 where that stays within 0.1 mm.

The full model file of a sex holds every method's per-facet maps (the
reference path and the paper's experiments need them; about 19 MB a method)
and float32 bases: 128 MB. A user who reshapes, imputes or fits a scan needs
far less: per method the collapsed basis and the measure basis, the residual
and smooth modes, the Imputer's statistics, the definition. :func:`compact_arrays`
keeps those, drops the per-facet maps (W, Q0), and stores a basis in float16
when the largest vertex error that can make, with every feature and mode as
far out as an answered body takes them (FEATURE_RANGE std), stays within
TOLERANCE: the model then answers within 0.1 mm of the full one. It is what
ships as the package's default model, so a fresh install answers before any
training (``tools/derive_compact_models.py`` writes it from the trained default).
"""

from __future__ import annotations

import numpy as np

__all__ = ["compact_arrays", "half_error", "COMPACT_METHODS", "TOLERANCE", "FEATURE_RANGE", "SMOOTH_RANGE"]

COMPACT_METHODS = ("local_all", "rfe")  # the default method and the paper's RFE-local
TOLERANCE = 1e-4  # metres: the most a compact body's vertex may move from the full model's
FEATURE_RANGE = 4.0  # std: the furthest a feature or residual mode goes in an answered body
SMOOTH_RANGE = 0.1  # metres: the largest refinement coefficient of a smooth mode (its corrections are millimetres)


def half_error(a: np.ndarray, axis: int, constant_last: bool = False, scale: float = FEATURE_RANGE) -> float:
    """The largest vertex error (metres) storing ``a`` in float16 can make: over the vertices, the sum along
    ``axis`` (the features or modes) of each coefficient's rounding error times ``scale``, the most a feature
    or mode goes (FEATURE_RANGE std; once for a last constant column)."""
    err = np.abs(a.astype(np.float16).astype(np.float64) - a)
    weights = np.full(a.shape[axis], scale)
    if constant_last:
        weights[-1] = 1.0
    shape = [1] * a.ndim
    shape[axis] = -1
    return float((err * weights.reshape(shape)).sum(axis=axis).max())


def _maybe_half(a: np.ndarray, axis: int, constant_last: bool = False,
                scale: float = FEATURE_RANGE) -> tuple[np.ndarray, float]:
    error = half_error(a, axis, constant_last, scale)
    return (a.astype(np.float16), error) if error <= TOLERANCE else (a, 0.0)


def compact_arrays(arrays: dict[str, np.ndarray], methods: tuple[str, ...]) -> tuple[dict, dict[str, float]]:
    """A model file's arrays for the compact file: only ``methods``, no per-facet maps, float16 where it stays
    within TOLERANCE. Returns ``(arrays, {array: the largest vertex error its float16 can make, metres})``."""
    out, errors = {}, {}
    for key, a in arrays.items():
        name, _, field = key.partition(".")
        if field in ("w", "q0", "basis", "volume"):
            if name not in methods or field in ("w", "q0"):
                continue
        if field == "basis":  # (V, 3, D + 1): the features, then the constant
            a, errors[key] = _maybe_half(a, axis=2, constant_last=True)
        elif key == "residual_modes":  # (K, V, 3), one population std each
            a, errors[key] = _maybe_half(a, axis=0)
        elif key == "smooth_modes":  # (V, S) orthonormal; refinement's coefficients are metres, at most SMOOTH_RANGE
            a, errors[key] = _maybe_half(a, axis=1, scale=SMOOTH_RANGE)
        out[key] = a
    return out, errors
