"""The figures of ``docs/results.md``: locality edits coloured by displacement, and the teaser."""

from __future__ import annotations

import io

import numpy as np

from jaxbody.evaluation.experiments import rebuild
from jaxbody.evaluation.render import contact_sheet, render
from jaxbody.measurements.names import MEASUREMENT_NAMES
from jaxbody.model.maps import METHODS

__all__ = ["locality_figure", "teaser", "png"]


def _displacement_colours(v, base, scale_mm):
    d = np.linalg.norm(v - base, axis=1) * 1000 / scale_mm
    d = np.clip(d, 0, 1)[:, None]
    cold, hot = np.array([0.75, 0.78, 0.85]), np.array([0.85, 0.1, 0.05])
    return (1 - d) * cold + d * hot


def png(image: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG")
    return buf.getvalue()


def locality_figure(model, bodies, edit, height_px=360) -> bytes:
    scale = max(np.linalg.norm(bodies[(edit, m)] - bodies[("base", m)], axis=1).max() for m in METHODS) * 1000
    faces = np.asarray(model.faces)
    images = [render(bodies[(edit, m)], faces, height_px=height_px, extent=(-0.6, 0.6, -0.05, 2.0),
                     vertex_colors=_displacement_colours(bodies[(edit, m)], bodies[("base", m)], scale))
              for m in METHODS]
    return png(contact_sheet(images))


def teaser(model, names=("height", "weight", "chest", "maximum_hip"), height_px=360) -> tuple[bytes, list]:
    """Bodies with one parameter at +3 std (the others imputed), RFE-local, next to the mean body."""
    tm = np.asarray(model.train_measurements)
    mean, std = tm.mean(0), tm.std(0)
    faces = np.asarray(model.faces)
    images = [render(rebuild(model, mean[None], "rfe")[0], faces, height_px=height_px, extent=(-0.6, 0.6, -0.05, 2.1))]
    used = []
    for name in names:
        i = MEASUREMENT_NAMES.index(name)
        q = np.full((1, 19), np.nan)
        q[0, i] = mean[i] + 3 * std[i]
        values = model.imputer.impute(q).values[0]
        used.append((name, float(values[i])))
        v = rebuild(model, values[None], "rfe")[0]
        images.append(render(v, faces, height_px=height_px, extent=(-0.6, 0.6, -0.05, 2.1)))
    return png(contact_sheet(images)), used


