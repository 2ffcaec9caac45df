"""Fuzz tests (hypothesis): every reader and input handler raises only its documented errors.

The measurement-string parser, the OBJ / PLY / STL and control-point readers, the model, dataset and
definition loaders, and reshape's and the Imputer's request handling, each on generated input: a result, or
one of the documented types (ValueError, its kinds FileFormatError and ScanError, TypeError, OSError), never
an IndexError, KeyError, AttributeError or a numpy message. Examples per test are set to matter in CI.
"""

import string
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxbody.measurements.names import MEASUREMENT_NAMES

from .conftest import rewritten_container

DOCUMENTED = (ValueError, TypeError, OSError)
FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                         HealthCheck.too_slow])
SLOW_FUZZ = settings(FUZZ, max_examples=40)

names = st.sampled_from(MEASUREMENT_NAMES) | st.text(string.ascii_lowercase + "_", max_size=12)
numbers = st.floats(allow_nan=True, allow_infinity=True) | st.integers(-10**30, 10**30)
units = st.sampled_from(["", "mm", "cm", "m", "in", "kg", "lb", "ft", "furlong", "KG", "e5", "."])
tokens = st.one_of(
    st.builds(lambda n, v, u: f"{n}={v}{u}", names, numbers, units),
    st.text(string.printable, max_size=30),
    st.text(max_size=20),  # any unicode
)


def _only_documented(fn, *args, **kwargs):
    try:
        return fn(*args, **kwargs)
    except DOCUMENTED:
        return None


@FUZZ
@given(st.lists(tokens, max_size=6))
def test_measurement_strings(items):
    from jaxbody.measurements.units import parse_assignments

    out = _only_documented(parse_assignments, items)
    if out is not None:
        assert set(out) <= set(MEASUREMENT_NAMES) and all(isinstance(v, float) for v in out.values())


values = st.recursive(
    numbers | st.text(max_size=5) | st.booleans() | st.none() | st.complex_numbers(),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=3), inner, max_size=2),
    max_leaves=6)
requests = st.one_of(st.dictionaries(names | st.integers(), values, max_size=4),
                     st.dictionaries(st.sampled_from(MEASUREMENT_NAMES), st.floats(0.5, 3000.0), max_size=5),
                     values)


@FUZZ
@given(requests)
def test_request_handling(request_):
    from jaxbody.measurements.request import query_rows, request_rows

    out = _only_documented(request_rows, request_)
    if out is not None:
        rows, batch = out
        assert rows.ndim == 2 and rows.shape[1] == 19 and rows.dtype == np.float64
    _only_documented(query_rows, request_)


@SLOW_FUZZ
@given(st.dictionaries(st.sampled_from(MEASUREMENT_NAMES), st.floats(-1e6, 1e13) | st.sampled_from(
    [0.0, float("nan"), float("inf")]), max_size=5))
def test_reshape_answers_or_refuses(mini_model, request_):
    body = _only_documented(mini_model.reshape, request_)
    if body is not None:
        measured = np.array(list(body.measured.values()))
        assert np.isfinite(measured).all() and (measured > 0).all()
        for k, v in request_.items():
            assert body.used[k] == v
    imputed = _only_documented(mini_model.imputer.impute, request_)
    if imputed is not None:
        assert np.isfinite(imputed.values).all() and (imputed.values > 0).all()


obj_lines = st.one_of(
    st.builds(lambda xs: "v " + " ".join(xs), st.lists(st.sampled_from(["0", "1", "-1", "1e300", "nan", "x", "1e999",
                                                                         "0.5"]), max_size=4)),
    st.builds(lambda xs: "f " + " ".join(xs), st.lists(st.sampled_from(["1", "2", "3", "-1", "0", "4/1", "1//2",
                                                                         "99999999999999999999", "a"]), max_size=5)),
    st.text(string.printable, max_size=20))


@FUZZ
@given(st.lists(obj_lines, max_size=12) | st.binary(max_size=400).map(lambda b: b.decode("latin-1").splitlines()))
def test_obj_reader(lines):
    from jaxbody.data.mesh_io import load_mesh, read_points

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "m.obj"
        path.write_text("\n".join(lines), errors="replace")
        out = _only_documented(load_mesh, path)
        if out is not None:
            v, f = out
            assert v.shape[1] == 3 and (f.size == 0 or (f.min() >= 0 and f.max() < len(v)))
        _only_documented(read_points, path)


@pytest.fixture(scope="module")
def good_files(mini_model_path, tmp_path_factory):
    """Small valid files of each kind, to flip and cut."""
    import trimesh

    from jaxbody.measurements.loading import shipped_definition_path

    d = tmp_path_factory.mktemp("good")
    m = trimesh.creation.icosphere(subdivisions=1)
    for fmt in ("ply", "stl", "off"):
        (d / f"s.{fmt}").write_bytes(m.export(file_type=fmt) if fmt != "off" else m.export(file_type="off").encode())
    (d / "a.ply").write_text(m.export(file_type="ply", encoding="ascii").decode())
    return {"ply": (d / "s.ply").read_bytes(), "stl": (d / "s.stl").read_bytes(), "off": (d / "s.off").read_bytes(),
            "ascii.ply": (d / "a.ply").read_bytes(), "definition": shipped_definition_path("anny").read_bytes(),
            "model": Path(mini_model_path).read_bytes()}


def _damaged(data: bytes, flips, cut):
    b = bytearray(data[: max(1, int(len(data) * cut))])
    for pos, byte in flips:
        b[pos % len(b)] = byte
    return bytes(b)


damage = st.tuples(st.lists(st.tuples(st.integers(0, 2**31), st.integers(0, 255)), max_size=8),
                   st.floats(0.0, 1.0))


@FUZZ
@given(st.sampled_from(["ply", "stl", "off", "ascii.ply"]), damage)
def test_mesh_readers_on_damaged_files(good_files, kind, dmg):
    from jaxbody.data.mesh_io import load_mesh, read_points

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"m.{kind.split('.')[-1]}"
        path.write_bytes(_damaged(good_files[kind], *dmg))
        _only_documented(load_mesh, path)
        _only_documented(read_points, path)


control_lines = st.one_of(st.sampled_from(["#chest", "#height", "3", "-1", "1e9", "x"]),
                          st.builds(lambda a, b: f"{a} {b}", st.integers(-5, 20000), st.sampled_from(
                              ["0.5", "x", "1", "nan", "-3"])), st.text(string.printable, max_size=15))


@FUZZ
@given(st.lists(control_lines, max_size=15))
def test_control_point_reader(spring_mean, lines):
    from jaxbody.measurements.control_points import read_control_points

    vertices, faces = spring_mean
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "points.txt"
        path.write_text("\n".join(lines))
        _only_documented(read_control_points, path, faces, vertices)


@SLOW_FUZZ
@given(st.sampled_from(["definition", "model"]), damage)
def test_container_loaders_on_damaged_files(good_files, kind, dmg):
    from jaxbody.data.dataset import load_dataset
    from jaxbody.measurements.definition import read_definition
    from jaxbody.model.file import load_model

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "f.npz"
        path.write_bytes(_damaged(good_files[kind], *dmg))
        _only_documented(read_definition if kind == "definition" else load_model, path)
        _only_documented(load_dataset, path)


header_values = st.recursive(st.none() | st.booleans() | st.integers(-3, 10**6) | st.floats() | st.text(max_size=8),
                             lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner,
                                                                                         max_size=3), max_leaves=5)


@SLOW_FUZZ
@given(st.sampled_from(["sex", "methods", "config", "definition", "dataset_hash", "measurement_names",
                        "format_version"]), header_values, st.booleans())
def test_model_loader_on_well_formed_lies(mini_model_path, field, value, nested):
    """Header fields replaced by anything (the checksum recomputed): a FileFormatError, never a KeyError."""
    from jaxbody.errors import FileFormatError
    from jaxbody.model.file import load_model

    def edit(header, arrays):
        if nested and isinstance(header.get(field), dict) and header[field]:
            header[field][sorted(header[field])[0]] = value
        else:
            header[field] = value

    with tempfile.TemporaryDirectory() as d:
        try:
            load_model(rewritten_container(mini_model_path, Path(d) / "m.npz", edit))
        except FileFormatError:
            pass
