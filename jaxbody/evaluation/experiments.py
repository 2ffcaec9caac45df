"""The paper's experiments as composable steps: Table 2, locality, measurement-exact refinement.

Each function takes a trained model (and held-out bodies) and returns plain
rows of numbers; :mod:`jaxbody.evaluation.report` runs them all and writes
``docs/results.md``.
"""

from __future__ import annotations

import time

import numpy as np

from jaxbody.data.dataset import BodyDataset
from jaxbody.data.mesh_graph import place_on_floor
from jaxbody.measurements.measure import measure_batch
from jaxbody.measurements.names import MEASUREMENT_NAMES
from jaxbody.model.maps import METHODS
from jaxbody.online.maps import features_of, reshape_vertices
from jaxbody.online.refine import refine

__all__ = ["rebuild", "vertex_errors", "table2", "locality", "refinement_study", "test_split", "FEW_INPUTS",
           "LENGTHS", "CHUNK"]

LENGTHS = np.arange(1, len(MEASUREMENT_NAMES))
CHUNK = 100  # bodies per compiled reshape; the last chunk is padded
FEW_INPUTS = {
    "height + weight": ["height", "weight"],
    "height + weight + chest + natural waist + maximum hip": ["height", "weight", "chest", "natural_waist",
                                                              "maximum_hip"],
}


def rebuild(model, measurements: np.ndarray, method: str, chunk: int = CHUNK) -> np.ndarray:
    """(N, V, 3) float32 numpy bodies rebuilt from (N, 19) measurements by the collapsed path (padded chunks)."""
    measurements = np.asarray(measurements, np.float32)
    out = np.empty((len(measurements), model.n_vertices, 3), np.float32)
    for i in range(0, len(measurements), chunk):
        block = measurements[i:i + chunk]
        n = len(block)
        if n < chunk:
            block = np.concatenate([block, np.repeat(block[-1:], chunk - n, axis=0)])
        out[i:i + n] = np.asarray(reshape_vertices(model, features_of(model, block), method))[:n]
    return out


def vertex_errors(vertices: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Mean and 95th-percentile per-vertex distance (mm) over all bodies and vertices.

    Both sides are placed on the floor and centred first (the model's gauge).
    """
    d = np.linalg.norm(place_on_floor(vertices) - place_on_floor(truth), axis=-1) * 1000
    return float(d.mean()), float(np.percentile(d, 95))


def table2(model, test: BodyDataset, train_measurements: np.ndarray | None = None) -> list[dict]:
    """Rows of MAE per measurement for each method and case, and vertex errors on the test bodies."""
    truth = measure_batch(model.definition, test.vertices)
    rows = []
    for method in METHODS:
        cases = {"test, all 19": (truth, truth, test.vertices)}
        if train_measurements is not None:
            cases["training, all 19"] = (train_measurements, train_measurements, None)
        for name, keys in FEW_INPUTS.items():
            known = np.array([k in keys for k in MEASUREMENT_NAMES])
            cases[f"test, {name}"] = (model.imputer.impute(np.where(known, truth, np.nan)).values, truth,
                                        test.vertices)
        for case, (inputs, target, true_vertices) in cases.items():
            t0 = time.perf_counter()
            v = rebuild(model, inputs, method)
            per = np.abs(measure_batch(model.definition, v) - target).mean(0)
            row = dict(sex=model.sex, method=method, case=case, n=len(inputs),
                       mae=per, length_average=float(per[LENGTHS].mean()), seconds=time.perf_counter() - t0)
            if true_vertices is not None:
                row["vertex_mean"], row["vertex_p95"] = vertex_errors(v, true_vertices)
            rows.append(row)
    return rows


def locality(model, edits: dict[str, float]) -> tuple[list[dict], dict]:
    """From the mean body, change one measurement at a time (others fixed), for each method.

    Returns rows (edit, method, achieved change of the edited measurement and of
    every other one, mm) and the vertices {(edit, method): (V, 3)} with the base.
    """
    base_values = np.asarray(model.train_measurements).mean(0)
    rows, bodies = [], {}
    for method in METHODS:
        base_v = rebuild(model, base_values[None], method)[0]
        base_m = measure_batch(model.definition, base_v[None])[0]
        bodies[("base", method)] = base_v
        for name, delta in edits.items():
            values = base_values.copy()
            values[MEASUREMENT_NAMES.index(name)] += delta
            v = rebuild(model, values[None], method)[0]
            change = measure_batch(model.definition, v[None])[0] - base_m
            i = MEASUREMENT_NAMES.index(name)
            others = np.delete(np.arange(len(MEASUREMENT_NAMES)), [0, i])  # lengths other than the edited one
            rows.append(dict(edit=name, delta=delta, method=method, achieved=float(change[i]),
                             others_mean_abs=float(np.abs(change[others]).mean()),
                             others_max_abs=float(np.abs(change[others]).max()),
                             worst_other=MEASUREMENT_NAMES[others[np.argmax(np.abs(change[others]))]],
                             change=change))
            bodies[(name, method)] = v
    return rows, bodies


def refinement_study(model, test: BodyDataset, n: int) -> dict:
    """MAE and vertex error of RFE-local bodies with and without measurement-exact refinement."""
    truth = measure_batch(model.definition, test.vertices[:n])
    plain = rebuild(model, truth, "rfe")
    t0 = time.perf_counter()
    refined = [refine(model, t, method="rfe", throw=False) for t in truth]
    seconds = (time.perf_counter() - t0) / n
    rv = np.stack([np.asarray(r.vertices) for r in refined])
    out = {}
    for label, v in (("RFE-local", plain), ("RFE-local + refinement", rv)):
        per = np.abs(measure_batch(model.definition, v) - truth).mean(0)
        out[label] = dict(mae=per, length_average=float(per[LENGTHS].mean()),
                          vertex=vertex_errors(v, test.vertices[:n]))
    out["converged"] = sum(r.converged for r in refined)
    out["n"] = n
    out["seconds_per_body"] = seconds
    return out


def test_split(model, dataset: BodyDataset) -> BodyDataset:
    """The model's held-out bodies, from the dataset it was trained on (hash-checked)."""
    if dataset.content_hash != model.dataset_hash:
        raise ValueError(
            f"the dataset (hash {dataset.content_hash[:12]}...) is not the one the {model.sex} model was "
            f"trained on ({model.dataset_hash[:12]}...): regenerate it with the model's config"
        )
    wanted = set(model.test_ids)
    return dataset.select(np.array([i in wanted for i in dataset.ids]))


