import numpy as np
import pytest


@pytest.fixture(scope="module")
def mini_setup(mini_model_path):
    from jaxbody.model.file import load_model
    from tests.conftest import quick_dataset

    female = load_model(mini_model_path)
    male = load_model(mini_model_path.parent / "model-male.npz")
    data = {"female": quick_dataset("female"), "male": quick_dataset("male")}
    return {"female": female, "male": male}, data


@pytest.mark.slow
def test_run_evaluation_miniature(mini_setup, tmp_path):
    from jaxbody.evaluation.report import run_evaluation

    models, data = mini_setup
    path = run_evaluation(models, data, tmp_path, n_train=10, n_refine=2, log=lambda *a: None)
    text = path.read_text()
    for heading in ("## Table 2", "## Locality", "## Teaser", "## Measurement-exact refinement", "## Goal"):
        assert heading in text
    for sex in ("female", "male"):
        for fig in (f"locality_gluteal_hip_{sex}.png", f"locality_chest_{sex}.png", f"teaser_{sex}.png"):
            assert (tmp_path / "figures" / fig).stat().st_size > 1000
    import csv

    with open(tmp_path / "results" / "table2.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * 5 * 4  # sexes x methods x cases
    assert all(np.isfinite(float(r["length_average_mm"])) for r in rows)
    # The table's numbers against an independent rebuild: each held-out body through the per-facet maps and the
    # reference vertex solve (the collapsed path is what the table uses), measured and compared with its truth.
    from jaxbody.data.mesh_graph import place_on_floor
    from jaxbody.evaluation.experiments import test_split
    from jaxbody.measurements.measure import measure_batch
    from jaxbody.online.maps import features_of
    from jaxbody.online.reshape import reshape_vertices_reference

    for sex, model in models.items():
        test = test_split(model, data[sex])
        truth = measure_batch(model.definition, test.vertices)
        x = features_of(model, truth.astype(np.float32))
        ref = np.stack([reshape_vertices_reference(model, xi, "rfe") for xi in np.asarray(x)])
        mae = np.abs(measure_batch(model.definition, ref) - truth).mean(0)
        row = next(r for r in rows if (r["sex"], r["method"], r["case"]) == (sex, "rfe", "test, all 19"))
        assert int(row["n"]) == len(test)
        assert float(row["length_average_mm"]) == pytest.approx(mae[1:].mean(), abs=0.05)
        assert float(row["weight"]) == pytest.approx(mae[0], abs=0.01)
        vertex = np.linalg.norm(ref - place_on_floor(test.vertices), axis=2).mean() * 1000  # ref is on the floor
        assert float(row["vertex_mean_mm"]) == pytest.approx(vertex, abs=0.05)
        assert float(row["length_average_mm"]) > 0.1  # a rebuild that measures, not a copy of the truth


@pytest.mark.slow
def test_refine_raises_when_it_does_not_converge(mini_setup):
    from jaxbody.errors import ConvergenceError
    from jaxbody.online.refine import refine

    models, _ = mini_setup
    model = models["female"]
    target = np.asarray(model.test_measurements[0]) + 30.0  # far from the start: one step cannot reach it
    with pytest.raises(ConvergenceError, match="refine did not converge") as info:
        refine(model, target, max_steps=1)
    assert info.value.residual > 1.0
    result = refine(model, target, max_steps=1, throw=False)
    assert not result.converged and result.residual > 1.0


@pytest.mark.slow
def test_refinement_matches_measurements(mini_setup):
    from jaxbody.evaluation.experiments import rebuild, test_split
    from jaxbody.measurements.measure import measure_batch
    from jaxbody.online.refine import refine

    models, data = mini_setup
    model = models["female"]
    test = test_split(model, data["female"])
    truth = measure_batch(model.definition, test.vertices[:1])[0]
    before = np.abs(measure_batch(model.definition, rebuild(model, truth[None], "rfe"))[0] - truth)[1:].mean()
    r = refine(model, truth)
    after = np.abs(measure_batch(model.definition, np.asarray(r.vertices)[None])[0] - truth)[1:].mean()
    assert r.converged and after < 1.0 and after < before


def test_test_split_checks_hash(mini_setup):
    from jaxbody.evaluation.experiments import test_split

    models, data = mini_setup
    with pytest.raises(ValueError, match="not the one"):
        test_split(models["female"], data["male"])
    assert len(test_split(models["female"], data["female"])) == 4


@pytest.mark.slow
def test_notebook_runs(mini_model_path, monkeypatch):
    from pathlib import Path

    import nbformat
    from nbclient import NotebookClient

    from jaxbody.compilation_cache import environment

    # The kernel compiles as a library user's does (jaxbody leaves JAX's settings alone there); pointing it at the
    # persistent compilation cache the command line fills saves it a fresh compile of each solve.
    for name, value in environment().items():
        monkeypatch.setenv(name, value)
    monkeypatch.setenv("JAXBODY_CACHE", str(mini_model_path.parent))
    path = Path(__file__).resolve().parents[1] / "notebooks" / "explore.ipynb"
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    assert sum("image/png" in o.get("data", {}) for o in outputs) == 2
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    # What it teaches: exact bodies, a file read back, a table read in its units, a scan measured, warnings.
    assert "exact body  1650.0" in text and "measured again from the GLB: 1650.0 mm tall" in text
    assert "'waist_in': ('natural_waist', 'in')" in text and "from the scan" in text
    assert "-> refused: height = 165 mm" in text and "warnings: far outside the population" in text
