"""Smooth, body-like changes of a standing mesh: bodies from outside a model, of our own making.

Used to test the inverse mode on meshes that are not the model's (the SPRING
means warped as people differ: taller and slimmer, a fuller belly, a fuller
seat, fuller all round), by ``benchmarks/inverse_spring.py`` and
``tools/derive_scan_thresholds.py``. Amplitudes are drawn from the caller's
generator, so a seed gives the same warps.
"""

from __future__ import annotations

import numpy as np

__all__ = ["WARPS", "warp"]

WARPS = ("taller and slimmer", "fuller belly", "fuller seat", "fuller all round")


def warp(v: np.ndarray, name: str, rng: np.random.Generator) -> np.ndarray:
    """A smooth, body-like change of a standing mesh (V, 3) metres, z up; amplitudes drawn from rng."""
    z0, z1 = v[:, 2].min(), v[:, 2].max()
    h = (v[:, 2] - z0) / (z1 - z0)
    torso = (h > 0.45) & (h < 0.75)
    axis = v[torso, :2].mean(0)
    front = _front(v, h)
    out = v.copy()
    if name == "taller and slimmer":
        s = rng.uniform(1.02, 1.05)
        out[:, 2] = z0 + (v[:, 2] - z0) * s
        out[:, :2] = axis + (v[:, :2] - axis) / np.sqrt(s)
        return out
    radial = v[:, :2] - axis
    if name == "fuller all round":
        return np.column_stack([axis + radial * rng.uniform(1.04, 1.08), v[:, 2]])
    centre, amplitude = (0.58, rng.uniform(0.02, 0.04)) if name == "fuller belly" else (0.49, rng.uniform(0.015, 0.03))
    side = 1.0 if name == "fuller belly" else -1.0
    facing = np.clip(side * radial @ front / (np.linalg.norm(radial, axis=1) + 1e-9), 0.0, None)
    near_trunk = np.exp(-0.5 * (radial @ np.array([-front[1], front[0]]) / 0.12) ** 2)
    bump = amplitude * np.exp(-0.5 * ((h - centre) / 0.06) ** 2) * facing**2 * near_trunk
    out[:, :2] += bump[:, None] * side * front
    return out


def _front(v, h):
    """The horizontal unit direction the body faces: from the heels' side of the feet to the toes'."""
    feet = v[h < 0.04, :2]
    shins = v[(h > 0.1) & (h < 0.2), :2]
    d = feet.mean(0) - shins.mean(0)
    return d / np.linalg.norm(d)
