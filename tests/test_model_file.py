"""The model artifact: a self-contained file, derived arrays built once, the Imputer's statistics carried."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from .conftest import rewritten_container


def test_reference_means_are_the_shipped_real_people():
    """The sex check's constants (kept in the model file's module so loading reads nothing else) are the
    release's real people's means, rounded."""
    from jaxbody.measurements.real_people import real_statistics
    from jaxbody.model.file import REFERENCE_MEANS

    for sex, ref in REFERENCE_MEANS.items():
        np.testing.assert_allclose(ref, real_statistics(sex).mean, atol=0.5)


@pytest.mark.slow
def test_a_model_file_answers_without_the_shipped_real_people(mini_model_path, tmp_path):
    """A fresh interpreter with real_people.npz replaced by garbage still loads the model and reshapes."""
    garbage = tmp_path / "real_people.npz"
    garbage.write_bytes(b"not a container at all")
    script = f"""
import jaxbody.measurements.real_people as rp
rp.shipped_path = lambda: __import__("pathlib").Path({str(garbage)!r})
import jaxbody
model = jaxbody.load_model({str(mini_model_path)!r})
body = model.reshape({{"height": 1650, "weight": 60}})
assert abs(body.measured["height"] - 1650) < 40, body.measured
try:
    rp.real_statistics("female")
except Exception as e:
    print("shipped file unreadable:", type(e).__name__)
print("ok", model.plausible_source)
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "shipped file unreadable: FileFormatError" in out.stdout and "ok real people" in out.stdout


def test_the_model_carries_its_own_imputer_statistics(mini_model_path, mini_model, tmp_path):
    """What the file stores is what the model imputes with (a model trained on other people keeps theirs)."""
    from jaxbody.model.file import load_model

    def shift(header, arrays):
        arrays["imputer.mean"] = arrays["imputer.mean"] + 10.0

    other = load_model(rewritten_container(mini_model_path, tmp_path / "m.npz", shift))
    np.testing.assert_allclose(np.asarray(other.imputer.mean), np.asarray(mini_model.imputer.mean) + 10.0)
    q = {"height": 1650.0}
    a = mini_model.imputer.impute(q, check=False).as_dict()
    b = other.imputer.impute(q, check=False).as_dict()
    assert abs(b["chest"] - a["chest"]) > 1.0  # the file's statistics, not the shipped ones
    np.testing.assert_array_equal(other.plausible_low, mini_model.plausible_low)
    assert other.plausible_source == mini_model.plausible_source


def test_derived_arrays_are_fields_built_once(mini_model):
    """Measure bases and exact spaces are the model's own fields, equal to fresh builds; the Imputer's arrays are
    float64 device arrays (no copy per call)."""
    import jax

    from jaxbody.model.exact_space import build_exact_space, incident_corners
    from jaxbody.model.measure_basis import build_measure_basis

    m = mini_model
    assert set(m.measure_bases) == set(m.methods) == set(m.exact_spaces)
    fresh = build_measure_basis(m.methods["rfe"], m.definition)
    for field in ("points", "heights", "volume"):
        np.testing.assert_allclose(np.asarray(getattr(m.measure_bases["rfe"], field)),
                                   np.asarray(getattr(fresh, field)), rtol=1e-6, atol=1e-9)
    incident = incident_corners(np.asarray(m.definition.volume_faces), m.definition.n_vertices)
    space = build_exact_space(m.methods["rfe"], m.residual_modes, m.template, m.feature_mean, m.feature_std,
                              m.definition, incident, m.local_fields)
    np.testing.assert_array_equal(np.asarray(space.segment_directions),
                                  np.asarray(m.exact_spaces["rfe"].segment_directions))
    for a in (m.imputer.mean, m.imputer.std, m.imputer.gram, m.imputer.inverses):
        assert isinstance(a, jax.Array) and a.dtype == np.float64


def test_no_module_level_caches_of_models():
    """Nothing keeps derived arrays per model object behind the model's back (id()-keyed dicts, weakrefs)."""
    package = Path(__file__).resolve().parents[1] / "jaxbody"
    offenders = [str(p) for p in package.rglob("*.py") if "weakref" in p.read_text() or "id(model" in p.read_text()]
    assert offenders == []


def test_old_names_warn_and_work(mini_model_path, tmp_path):
    import jaxbody
    from jaxbody.data import mesh_io

    with pytest.warns(DeprecationWarning, match="use load_model"):
        jaxbody.model.read_model(mini_model_path)
    v, f = np.eye(3), np.array([[0, 1, 2]])
    with pytest.warns(DeprecationWarning, match="use save_mesh"):
        mesh_io.write_mesh(tmp_path / "t.obj", v, f)
    with pytest.warns(DeprecationWarning, match="use load_mesh"):
        got, _ = jaxbody.read_mesh(tmp_path / "t.obj")
    np.testing.assert_allclose(got, v)


def test_every_error_type_is_exported_and_the_version_is_the_installed_one():
    from importlib import metadata

    import jaxbody
    import jaxbody.errors as errors

    for name in errors.__all__:
        assert getattr(jaxbody, name) is getattr(errors, name)
    assert jaxbody.__version__ == metadata.version("jaxbody")
    for name in ("ExactResult", "RefineResult", "Imputation", "ScanFit", "load_mesh", "save_mesh"):
        assert name in jaxbody.__all__ and getattr(jaxbody, name) is not None


def test_cli_passes_programming_errors_through(monkeypatch):
    """Only the documented errors become a one-line message; a TypeError from a bug keeps its traceback."""
    from jaxbody import cli

    def broken(args):
        raise TypeError("a bug")

    parser = cli.build_parser()
    args = parser.parse_args(["measure", "x.obj"])
    monkeypatch.setattr(cli, "build_parser", lambda: type("P", (), {"parse_args": lambda self, argv: args})())
    args.func = broken
    with pytest.raises(TypeError, match="a bug"):
        cli.main(["measure", "x.obj"])


def test_help_starts_fast():
    """``jaxbody --help`` imports no JAX: the command line's sub-packages load their names when first used."""
    script = "import sys, jaxbody.cli; jaxbody.cli.build_parser(); print(sorted(m for m in ('jax', 'torch', 'anny', " \
             "'trimesh') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and json.loads(out.stdout.replace("'", '"')) == [], out.stdout + out.stderr


@pytest.mark.skipif(shutil.which("jaxbody") is None, reason="needs the installed jaxbody command")
def test_help_command_exits_cleanly():
    out = subprocess.run(["jaxbody", "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "reshape" in out.stdout


def test_a_compact_model_answers_as_the_full_one(mini_model, tmp_path):
    """The compact file keeps the default method and RFE-local, no per-facet maps, float16 only where that stays
    within 0.1 mm: its bodies are the full model's within 0.1 mm."""
    from jaxbody.model.compact import COMPACT_METHODS, TOLERANCE
    from jaxbody.model.file import load_model, save_model

    full_path, small_path = save_model(mini_model, tmp_path / "full.npz"), tmp_path / "small.npz"
    save_model(mini_model, small_path, compact=True)
    small = load_model(small_path)
    assert tuple(small.methods) == COMPACT_METHODS and small.methods["rfe"].w is None
    assert small_path.stat().st_size < 0.5 * full_path.stat().st_size
    rows = {k: np.asarray(mini_model.test_measurements)[:, i] for i, k in
            enumerate(__import__("jaxbody").MEASUREMENT_NAMES)}
    for method in COMPACT_METHODS:
        a, b = mini_model.reshape(rows, method).vertices, small.reshape(rows, method).vertices
        assert np.abs(a - b).max() <= TOLERANCE
    exact = small.reshape({"height": 1650.0, "weight": 60.0}, exact=True)
    assert abs(exact.measured["height"] - 1650.0) <= 0.5
    with pytest.raises(ValueError, match="compact model"):
        small.reshape({"height": 1650.0}, solver="reference")
    with pytest.raises(ValueError, match="method must be one of"):
        small.reshape({"height": 1650.0}, method="spring")


def test_half_error_bounds_the_vertex_error():
    """half_error is the largest vertex error float16 rounding can make with features at FEATURE_RANGE std."""
    from jaxbody.model.compact import FEATURE_RANGE, half_error

    rng = np.random.default_rng(0)
    basis = rng.normal(scale=0.02, size=(50, 3, 5))
    x = np.sign(rng.normal(size=(200, 4))) * FEATURE_RANGE  # corners of the feature box
    xt = np.column_stack([x, np.ones(len(x))])
    err = np.abs(np.einsum("vcd,bd->bvc", basis.astype(np.float16).astype(np.float64) - basis, xt)).max()
    assert err <= half_error(basis, axis=2, constant_last=True) + 1e-15


@pytest.mark.slow
def test_a_fresh_install_answers_with_the_shipped_models(tmp_path):
    """An empty cache (no Anny build, no training): ``jaxbody reshape -o`` answers with the compact model that ships
    in the package, and ``jaxbody measure`` reads the body back."""
    import os

    from jaxbody.model.file import shipped_model_path

    if not all(shipped_model_path(s).exists() for s in ("female", "male")):
        pytest.skip("the compact default models are not built in this tree (tools/derive_compact_models.py)")
    env = dict(os.environ, JAXBODY_CACHE=str(tmp_path / "cache"))
    out = subprocess.run(["jaxbody", "reshape", "--sex", "male", "height=178cm", "weight=78kg", "-o",
                          str(tmp_path / "b.obj"), "--json"], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    assert abs(res["measured"]["height"] - 1780) <= 0.5 and abs(res["measured"]["weight"] - 78) <= 0.05
    assert not (tmp_path / "cache" / "model-male.npz").exists()  # nothing was trained
    got = subprocess.run(["jaxbody", "measure", str(tmp_path / "b.obj"), "--json"], capture_output=True, text=True,
                         env=env, timeout=300)
    assert got.returncode == 0, got.stderr
    assert abs(json.loads(got.stdout)["height"] - 1780) <= 0.5
