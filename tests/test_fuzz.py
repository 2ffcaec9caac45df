"""Fuzz tests (hypothesis): every reader and input handler raises only its documented errors, and every
answer it gives is right.

The measurement-string parser, the OBJ / PLY / STL and control-point readers, the model, dataset and
definition loaders, and reshape's and the Imputer's request handling, each on generated input: a result, or
one of the documented types (ValueError, its kinds FileFormatError and ScanError, TypeError, OSError), never
an IndexError, KeyError, AttributeError or a numpy message: a ValueError or TypeError counts only when jaxbody
raised it, with a message of its own (:func:`_only_documented`). An accepted request's body is measured again
on its own mesh: in exact mode it measures its given values to the answer's tolerance, and in either mode it
lies inside the refusal limits (body mass index, distance from real people). A model file whose header lies
(its checksum recomputed) is refused, or loads as the very model it was. Examples per test are set to matter
in CI.
"""

import re
import string
import tempfile
import traceback
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import jaxbody
from jaxbody.errors import ConvergenceError
from jaxbody.measurements.names import MEASUREMENT_NAMES
from jaxbody.model.methods import METHODS

from .conftest import rewritten_container

DOCUMENTED = (ValueError, TypeError, OSError)
JAXBODY = Path(jaxbody.__file__).resolve().parent
# How numpy, JAX and Python word their own errors: a message jaxbody lets through instead of saying what was wrong.
BARE = re.compile("|".join((
    r"could not convert", r"invalid literal for", r"setting an array element", r"operands could not be broadcast",
    r"could not broadcast", r"cannot reshape", r"[Cc]annot cast", r"unsupported operand",
    r"'[^']+' not supported between", r"index -?\d+ is out of bounds", r"axis -?\d+ is out of bounds",
    r"too many indices", r"only integer scalar arrays", r"[Tt]he truth value of an array", r"zero-size array",
    r"(int|float|complex)\(\) argument", r"must be real number", r"object of type", r"'[^']+' object (is not|has no)",
    r"[Ii]ncompatible shapes", r"Unable to allocate", r"all the input array", r"need at least one array",
    r"'[^']+' codec can't", r"[Ee]xpecting (value|property name)", r"Singular matrix", r"int too large",
    r"math domain error", r"array must not contain", r"expected str, bytes", r"argument of type", r"unhashable type",
    r"\w+ indices must be", r"can only concatenate", r"bad operand type", r"(not enough|too many) values to unpack",
    r"embedded null")))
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


def _own_message(e: BaseException) -> bool:
    """Whether a ValueError or TypeError is jaxbody's own: raised in the package (not by numpy, JAX or a library
    it calls), with a message that is not one of theirs passed on bare (numpy's ``float()`` of a bad string
    raises in the caller's frame, so the frame alone does not tell)."""
    frames = traceback.extract_tb(e.__traceback__)
    return bool(frames) and Path(frames[-1].filename).resolve().is_relative_to(JAXBODY) and not BARE.match(str(e))


def _only_documented(fn, *args, **kwargs):
    """``fn(*args, **kwargs)``, or None when it refused as documented: an OSError, or a ValueError or TypeError
    that is jaxbody's own (:func:`_own_message`); any other error fails the test."""
    try:
        return fn(*args, **kwargs)
    except (ValueError, TypeError) as e:
        if not _own_message(e):
            raise AssertionError(f"not jaxbody's own message: {type(e).__name__}: {e}") from e
        return None
    except OSError:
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


def _remeasured(model, body) -> np.ndarray:
    """(19,) what the answered body's own mesh measures (mm, kg), measured apart from the answer's own values."""
    from jaxbody.measurements.measure import measure

    return np.asarray(measure(model.definition, np.asarray(body.vertices)), np.float64)


def _tolerance() -> np.ndarray:
    """(19,) exact mode's tolerance (0.05 kg, then 0.5 mm)."""
    from jaxbody.online.exact import TOLERANCE, UNITS

    return TOLERANCE * np.asarray(UNITS, np.float64)


# A request by where each given value lies in the model's plausible range (0: its low end, 1: its high end), so
# that the extremes, and the combinations no person has, are drawn as often as ordinary values.
placed = st.dictionaries(st.sampled_from(MEASUREMENT_NAMES), st.floats(0.0, 1.0), min_size=1, max_size=4)


def _placed_request(model, where: dict) -> dict:
    low, high, _ = model.plausible_range
    return {k: float(low[i] + u * (high[i] - low[i])) for k, u in where.items()
            for i in [MEASUREMENT_NAMES.index(k)]}


def _answer(model, request_, exact: bool):
    """The body for a request, or None where it was refused as documented (a ConvergenceError in exact mode
    too: a request the body space cannot reach)."""
    try:
        return _only_documented(model.reshape, request_, exact=exact)
    except ConvergenceError:
        return None


@SLOW_FUZZ
@given(placed)
def test_an_exact_answer_measures_its_given_values(mini_model, where):
    """Exact mode: the accepted body's own mesh measures every given value to 0.5 mm and 0.05 kg, and the
    values the body says it measures are what its mesh measures."""
    request_ = _placed_request(mini_model, where)
    body = _answer(mini_model, request_, exact=True)
    if body is None:
        return
    got, tol = _remeasured(mini_model, body), _tolerance()
    for k, v in request_.items():
        i = MEASUREMENT_NAMES.index(k)
        assert abs(got[i] - v) <= tol[i], f"{k}: asked {v:.2f}, the body measures {got[i]:.2f}"
    claimed = np.array([body.measured[k] for k in MEASUREMENT_NAMES])
    assert (np.abs(claimed - got) <= tol).all(), f"claimed {claimed}, measured {got}"


@SLOW_FUZZ
@given(placed, st.booleans())
def test_every_accepted_body_lies_inside_the_refusal_limits(mini_model, where, exact):
    """Plain or exact: an accepted body, measured on its own mesh, has a body mass index within BMI_LIMITS and
    lies less than REFUSE_DISTANCE from real people (the answered body judged, not only the given values)."""
    from jaxbody.measurements.plausibility import BMI_LIMITS, REFUSE_DISTANCE, distance

    request_ = _placed_request(mini_model, where)
    body = _answer(mini_model, request_, exact=exact)
    if body is None:
        return
    got = _remeasured(mini_model, body)
    w, h = MEASUREMENT_NAMES.index("weight"), MEASUREMENT_NAMES.index("height")
    bmi = got[w] / (got[h] / 1000) ** 2
    assert BMI_LIMITS[0] <= bmi <= BMI_LIMITS[1], f"{request_} built a body of BMI {bmi:.1f}"
    far = distance(mini_model.imputer, got)[0]
    assert far < REFUSE_DISTANCE, f"{request_} built a body {far:.1f} std from real people"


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
# Lies a forger would tell: near the truth, of the right type (a row count, a density, the other sex, a subset of
# the methods, another topology's name), as well as anything at all.
header_lies = header_values | st.integers(21, 5000) | st.floats(900.0, 1100.0) | st.sampled_from(
    ["female", "male", "anny", "spring", "custom"]) | st.lists(st.sampled_from(METHODS), min_size=1, max_size=5)
HEADER_FIELDS = ("sex", "methods", "config", "definition", "dataset_hash", "measurement_names", "imputer_n",
                 "plausible_source", "compact", "format", "format_version")


class _Original:
    """The mini model, its file and what it answers, to hold an accepted forged file against (with a short repr:
    hypothesis prints a failing test's arguments)."""

    def __init__(self, model, path):
        self.model, self.path, self.request = model, path, {"height": 1650.0, "weight": 60.0}
        self.answers = {m: model.reshape(self.request, method=m, exact=False) for m in model.methods}

    def __repr__(self):
        return f"the mini model at {self.path}"


@pytest.fixture(scope="module")
def original(mini_model, mini_model_path):
    return _Original(mini_model, mini_model_path)


@pytest.mark.slow  # 30 s: each example writes and reads a whole model file
@SLOW_FUZZ
@given(st.sampled_from(HEADER_FIELDS), header_lies, st.booleans())
@example("imputer_n", 100, False)  # the Imputer's correlations are its Gram matrix over this count
@example("definition", 900.0, True)  # the first of the definition's fields: its density, within a body's range
@example("sex", "male", False)
@example("methods", ["rfe"], False)  # honest: some of the file's methods
@example("compact", True, False)
def test_model_loader_on_well_formed_lies(original, field, value, nested):
    """Header fields replaced by anything (the checksum recomputed): a FileFormatError, never a KeyError; and a
    file the loader accepts is used as the very model it was: the same sex, definition, Imputer and answers, its
    methods some of the file's. Only the records of how it was trained (config, dataset hash, the plausible
    range's description) may say anything of their type."""
    from jaxbody.errors import FileFormatError
    from jaxbody.measurements.definition import definition_header
    from jaxbody.measurements.plausibility import distance
    from jaxbody.model.file import load_model

    def edit(header, arrays):
        if nested and isinstance(header.get(field), dict) and header[field]:
            header[field][sorted(header[field])[0]] = value
        else:
            header[field] = value

    with tempfile.TemporaryDirectory() as d:
        try:
            model = load_model(rewritten_container(original.path, Path(d) / "m.npz", edit))
        except FileFormatError:
            return
    truth = original.model
    what = f"a header with {field} = {value!r}{' (nested)' if nested else ''} was accepted"
    assert model.sex == truth.sex, what
    assert definition_header(model.definition) == definition_header(truth.definition), what
    assert list(model.methods) and set(model.methods) <= set(truth.methods), what
    for a, b in ((model.imputer.mean, truth.imputer.mean), (model.imputer.std, truth.imputer.std)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=what)
    row = np.where(np.arange(19) < 3, np.asarray(truth.imputer.mean) * 1.1, np.nan)
    assert distance(model.imputer, row) == distance(truth.imputer, row), what  # the Imputer's row count and Gram
    for m in model.methods:
        body = model.reshape(original.request, method=m, exact=False)
        np.testing.assert_array_equal(body.vertices, original.answers[m].vertices, err_msg=f"{what}: method {m}")
        assert body.measured == original.answers[m].measured, f"{what}: method {m}"
        assert body.warnings == original.answers[m].warnings, f"{what}: method {m}"
