"""Bad input, as a careless or hostile user gives it: each finding of the hardening probe, refused cleanly.

Every case asserts the documented error type and a message that says what was wrong; the fuzz tests
(tests/test_fuzz.py) run the same entry points on generated input.
"""

import io
import json
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from jaxbody.cli import main
from jaxbody.errors import FileFormatError, PlausibilityWarning

from .conftest import rewritten_container


def cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


# --- 1. impossible requests -----------------------------------------------------------------------------------

@pytest.mark.parametrize("request_, error, text", [
    ({"height": 1650 + 2j}, TypeError, "complex"),
    ([("height", 1650)], TypeError, "dict"),
    ({"height": {"v": 1650}}, TypeError, "dict"),
    ({"height": "1650"}, TypeError, "string"),
    ({"height": True}, TypeError, "boolean"),
    (None, TypeError, "NoneType"),
    ({"height": [[1600, 1700]]}, ValueError, "shape"),
    ({"height": []}, ValueError, "empty"),
    ({"height": [1600, 1700], "weight": [60]}, ValueError, "equal lengths"),
    ({"heigth": 1650}, ValueError, "did you mean 'height'"),
    ({3: 1650}, TypeError, "strings"),
    ({"weight": -10, "height": 1650}, ValueError, "positive"),
    ({"height": float("inf")}, ValueError, "not a number"),
])
def test_reshape_refuses_malformed_requests(mini_model, request_, error, text):
    with pytest.raises(error, match=text):
        mini_model.reshape(request_)


def test_imputer_refuses_impossible_requests(mini_model):
    imp = mini_model.imputer
    with pytest.raises(ValueError, match="beyond any adult ever recorded"):
        imp.impute({"height": 1e12})
    with pytest.raises(ValueError, match="positive"):
        imp.impute({"height": -5.0})
    with pytest.raises(ValueError, match="body mass index"):
        imp.impute({"height": 1650.0, "weight": 27.0})
    with pytest.raises(TypeError, match="complex"):
        imp.impute({"height": 1650 + 1j})
    with pytest.raises(TypeError, match="dict"):
        imp.impute([("height", 1650)])
    with pytest.raises(ValueError, match="one person"):
        imp.impute({"height": [1600.0, 1700.0]})
    for draws in (0, 1, 10**9, 2.5):
        with pytest.raises(ValueError, match="draws must be a whole number from 2 to 1000"):
            imp.impute({"height": 1650.0}, draws=draws)
    with pytest.raises(ValueError, match="split the queries"):
        imp.impute(np.full((3000, 19), np.nan), draws=1000)
    # A far-fetched but possible request is answered, with a warning.
    with pytest.warns(PlausibilityWarning, match="far outside the population"):
        out = imp.impute({"height": 1650.0, "chest": 1450.0, "natural_waist": 600.0}).as_dict()
    assert all(v > 0 for v in out.values())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        imp.impute({"height": 1650.0, "weight": 60.0})  # a typical one: no warning


def test_imputer_fit_names_what_is_wrong_with_a_table():
    from jaxbody.model.imputer import Imputer

    x = np.abs(np.random.default_rng(0).normal(size=(50, 19))) * 100 + 500
    dup = x.copy()
    dup[:, 3] = 2 * dup[:, 2]
    with pytest.raises(ValueError, match="neck and chest are the same column up to scale"):
        Imputer.fit(dup)
    const = x.copy()
    const[:, 4] = 7.0
    with pytest.raises(ValueError, match="constant columns"):
        Imputer.fit(const)
    with pytest.raises(ValueError, match="shape"):
        Imputer.fit(x[:, :18])


def test_imputed_values_are_checked():
    from jaxbody.measurements.plausibility import check_imputed

    rows = np.array([[60.0, 1650.0, -3.0] + [500.0] * 16])
    given = np.zeros((1, 19), bool)
    given[0, :2] = True
    with pytest.raises(ValueError, match="neck -3 mm .imputed."):
        check_imputed(rows, given)
    check_imputed(np.abs(rows), given)


def test_human_limits(mini_model):
    from jaxbody.measurements.plausibility import HUMAN_LIMITS, check_request

    for name, (low, high) in HUMAN_LIMITS.items():
        row = np.full(19, np.nan)
        row[0 if name == "weight" else 1] = high * 1.01
        with pytest.raises(ValueError, match=f"{name} = .* beyond any adult"):
            check_request(mini_model.imputer, row)


def test_cli_refuses_impossible_requests(mini_model_path, capsys):
    model = ["--model", mini_model_path]
    for values, text in ((["weight=-10kg", "height=165cm"], "positive"), (["weight=0kg", "height=165cm"], "positive"),
                         (["height=165cm", "weight=60lb"], "body mass index"), (["weight=60"], "no unit"),
                         (["height=1.6.5cm"], "'1.6.5' is not a number"), (["height=1e12mm"], "plausible range")):
        rc, out, err = cli(capsys, "reshape", *values, *model, "--json")
        assert rc == 2 and out == "" and text in err and err.count("\n") == 1, err
    rc, _, err = cli(capsys, "impute", "height=165cm", "--draws", "1000000000", *model)
    assert rc == 2 and "--draws must be from 2 to 1000" in err
    rc, _, err = cli(capsys, "impute", "height=165cm", "--draws", "0", *model)
    assert rc == 2 and "--draws" in err


# --- 2. mesh inputs --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def body_files(mini_model, tmp_path_factory):
    from jaxbody.data.mesh_io import save_mesh

    d = tmp_path_factory.mktemp("meshes")
    body = mini_model.reshape({"height": 1650.0, "weight": 60.0})
    v, f = np.asarray(body.vertices, np.float64), np.asarray(body.faces)
    perm = np.random.default_rng(0).permutation(len(v))
    save_mesh(d / "ok.obj", v, f)
    save_mesh(d / "ok.stl", v, f)
    save_mesh(d / "ok.ply", v, f)
    save_mesh(d / "mm.obj", v * 1000, f)
    save_mesh(d / "cm.obj", v * 100, f)
    save_mesh(d / "perm.obj", v[perm], f)
    save_mesh(d / "zero.obj", v * 0, f)
    save_mesh(d / "yup.obj", v[:, [0, 2, 1]], f)
    # Another face list (every triangle's third corner moved to the next triangle's): not Anny's. The same
    # triangles in another order and winding are Anny's (tests/test_topology_faces.py).
    save_mesh(d / "otherfaces.obj", v, np.column_stack([f[:, :2], np.roll(f[:, 2], 1)]))
    (d / "huge.obj").write_text("v 1e300 0 0\n" * 3 + "v 1e999 0 0\nf 1 2 3\n")
    (d / "trunc.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\n")
    (d / "garbage.obj").write_bytes(os.urandom(3000))
    (d / "garbage.ply").write_bytes(os.urandom(3000))
    (d / "empty.stl").write_bytes(b"")
    return d, body


def test_measure_refuses_meshes_it_cannot_measure(body_files, capsys):
    d, body = body_files
    rc, out, _ = cli(capsys, "measure", d / "ok.obj", "--json")
    assert rc == 0
    ok = json.loads(out)
    assert ok["height"] == pytest.approx(body.measured["height"], abs=0.1)
    for name, text in (("mm.obj", "millimetres"), ("cm.obj", "centimetres"),
                       ("perm.obj", "not in the topology's order"),
                       ("zero.obj", "one point"), ("yup.obj", "Z-up"), ("otherfaces.obj", "another face list"),
                       ("huge.obj", "NaN or infinite"), ("trunc.ply", "could not be read"),
                       ("garbage.obj", "no vertices found"), ("garbage.ply", "could not be read"),
                       ("empty.stl", "empty.stl"), ("none.obj", "no mesh file"), (".", "is a folder")):
        rc, out, err = cli(capsys, "measure", d / name if name != "." else d, "--json")
        assert rc == 2 and out == "" and text in err and err.count("\n") == 1, (name, err)


@pytest.mark.parametrize("suffix", ["stl", "ply"])
def test_a_written_body_measures_as_it_was(body_files, capsys, suffix):
    """An STL keeps no vertex numbering: it is merged and renumbered from its face order (item 2)."""
    d, body = body_files
    from jaxbody.data.mesh_io import load_mesh

    v, f = load_mesh(d / f"ok.{suffix}")
    if suffix == "stl":
        assert len(v) == len(body.vertices)  # coincident corners merged
    rc, out, err = cli(capsys, "measure", d / f"ok.{suffix}", "--json")
    assert rc == 0, err
    got = json.loads(out)
    for k, want in body.measured.items():
        assert got[k] == pytest.approx(want, abs=0.05), k


def test_restore_vertex_order_refuses_a_mesh_of_another_topology():
    from jaxbody.data.faces import restore_vertex_order, topology_faces

    faces = topology_faces("anny")
    v = np.random.default_rng(0).normal(size=(int(faces.max()) + 1, 3))
    same_v, same_f = restore_vertex_order(v, faces, "anny")
    np.testing.assert_array_equal(same_v, v)
    # Corners the topology joins lie apart: not the topology, given back unchanged.
    corners = v[faces.reshape(-1)] + np.random.default_rng(1).normal(size=(faces.size, 3))
    out_v, out_f = restore_vertex_order(corners, np.arange(faces.size).reshape(-1, 3), "anny")
    assert out_v is corners
    assert topology_faces("no_such_topology") is None and topology_faces("../x") is None


def test_scan_inputs_are_refused_cleanly(body_files, mini_model_path, capsys):
    d, _ = body_files
    model = ["--model", mini_model_path]
    for name, text in (("trunc.ply", "could not be read"), ("garbage.obj", "no points found"),
                       ("garbage.ply", "could not be read"), ("none.ply", "no scan file")):
        rc, _, err = cli(capsys, "fit-scan", d / name, *model)
        assert rc == 2 and text in err and err.count("\n") == 1, (name, err)
    rc, _, err = cli(capsys, "fit-scan", d, *model)  # a folder is a batch: it needs an output folder
    assert rc == 2 and "--out-dir" in err
    rc, _, err = cli(capsys, "fit-scan", d / "mm.obj", *model)
    assert rc == 3 and "millimetres" in err
    from jaxbody.errors import ScanError
    from jaxbody.inverse.scan import check_scan

    with pytest.raises(ScanError, match="more than"):
        check_scan(np.zeros((10_000_001, 3), np.float32))


@pytest.mark.slow
def test_fit_scan_refuses_an_ellipsoid(mini_model_path, capsys, tmp_path):
    """Item 3: an icosphere scaled to 0.4 x 0.3 x 1.7 m is not a body, and nothing is written. It is refused first as a
    scan that does not place a body (it fits as well turned any way), else as no body (its gaps, its distance)."""
    import trimesh

    from jaxbody.data.mesh_io import save_mesh

    ico = trimesh.creation.icosphere(subdivisions=5)
    save_mesh(tmp_path / "ellipsoid.ply", ico.vertices * [0.2, 0.15, 0.85] + [0, 0, 0.85], ico.faces)
    rc, out, err = cli(capsys, "fit-scan", tmp_path / "ellipsoid.ply", "--model", mini_model_path,
                       "-o", tmp_path / "fit.obj")
    assert rc == 3 and ("does not tell where the body stands" in err or "not a body" in err) and out == "", err
    assert not (tmp_path / "fit.obj").exists()


# --- 3. model and dataset files --------------------------------------------------------------------------------

@pytest.mark.parametrize("name, edit, text", [
    ("density", lambda h, a: h["definition"].update(density=1.0), "density must be a body's"),
    ("sex", lambda h, a: h.update(sex="male"), "training bodies are female"),
    ("names", lambda h, a: h.update(measurement_names=h["measurement_names"][::-1]), "measurement names"),
    ("basis_nan", lambda h, a: a.update({"rfe.basis": a["rfe.basis"] * np.nan}), "NaN"),
    ("masks_float", lambda h, a: a.update(masks=a["masks"].astype(np.float32)), "booleans"),
    ("point_oob", lambda h, a: a.update({"definition.point_vertices": a["definition.point_vertices"] + 10**6}),
     "path points"),
    ("header_list", lambda h, a: h.update(methods={"x": 1}), "methods"),
    ("no_definition", lambda h, a: h.pop("definition"), "definition"),
    ("no_array", lambda h, a: a.pop("template"), "missing arrays"),
    ("ids_int", lambda h, a: a.update(test_ids=np.arange(len(a["test_ids"]))), "test_ids"),
])
def test_model_file_fields_are_validated(mini_model_path, tmp_path, name, edit, text):
    from jaxbody.model.file import load_model

    bad = rewritten_container(mini_model_path, tmp_path / f"{name}.npz", edit)
    with pytest.raises(FileFormatError, match=text):
        load_model(bad)


def test_edited_header_fails_the_checksum(mini_model_path, tmp_path):
    from jaxbody.model.file import load_model

    with np.load(mini_model_path) as z:
        header = json.loads(str(z["header"]))
        arrays = {k: z[k] for k in z.files if k != "header"}
    header["definition"]["density"] = 1.0
    buf = io.BytesIO()
    np.savez(buf, header=np.array(json.dumps(header)), **arrays)
    (tmp_path / "edited.npz").write_bytes(buf.getvalue())
    with pytest.raises(FileFormatError, match="checksum"):
        load_model(tmp_path / "edited.npz")
    (tmp_path / "random.npz").write_bytes(os.urandom(5000))
    with pytest.raises(FileFormatError, match="not a .npz archive") as info:
        load_model(tmp_path / "random.npz")
    assert "allow_pickle" not in str(info.value)
    with pytest.raises(TypeError, match="path"):
        load_model(123)


def test_dataset_fields_are_validated(mini_female, tmp_path):
    from jaxbody.data.dataset import load_dataset

    path = tmp_path / "d.npz"
    mini_female.save(path)
    for name, edit, text in (("prov", lambda h, a: h.pop("provenance"), "provenance"),
                             ("verts", lambda h, a: a.update(vertices=a["vertices"][:, :5]), "faces refer"),
                             ("sex", lambda h, a: a.update(sex=a["sex"][:2]), "one entry per body"),
                             ("nan", lambda h, a: a.update(vertices=a["vertices"] * np.nan), "NaN")):
        with pytest.raises(FileFormatError, match=text):
            load_dataset(rewritten_container(path, tmp_path / f"{name}.npz", edit))
    with pytest.raises(TypeError, match="path"):
        load_dataset(123)


# --- 4. no traceback: outputs checked first, sizes bounded -----------------------------------------------------

def test_outputs_are_checked_before_work(tmp_path, mini_model_path, capsys):
    (tmp_path / "afile").write_text("x")
    model = ["--model", mini_model_path]
    for target, text in ((tmp_path / "afile" / "x.obj", "is a file"), (tmp_path, "must end in"),
                         (tmp_path / "b.txt", "must end in")):
        rc, _, err = cli(capsys, "reshape", "height=165cm", *model, "-o", target)
        assert rc == 2 and text in err, err
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    # CI runs as root, who may write anywhere: the check asks os.access, so a folder it says no to stands in.
    import jaxbody.data.atomic as atomic

    real_access = os.access
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(atomic.os, "access", lambda p, mode: False if Path(p) == ro else real_access(p, mode))
        rc, _, err = cli(capsys, "reshape", "height=165cm", *model, "-o", ro / "x.obj")
    assert rc == 2 and f"no permission to write in {ro}" in err and not (ro / "x.obj").exists()
    rc, _, err = cli(capsys, "synth", "--sex", "female", "--n", "100000000", "-o", tmp_path / "x.npz")
    assert rc == 2 and "--n must be from 1 to 50000" in err
    rc, _, err = cli(capsys, "synth", "--sex", "female", "--n", "0", "-o", tmp_path / "x.npz")
    assert rc == 2 and "--n" in err


def test_file_size_limit_is_refused_before_work(tmp_path, mini_model_path):
    import resource

    from jaxbody.data.atomic import check_output_path

    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, hard))
    try:
        with pytest.raises(ValueError, match="ulimit -f"):
            check_output_path(str(tmp_path / "x.obj"), (".obj",), size_hint=2**21)
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))


# --- 6. files ---------------------------------------------------------------------------------------------------

def test_outputs_get_the_umask_and_symlinks_are_written_through(tmp_path):
    from jaxbody.data.atomic import TMP_SUFFIX, atomic_write_bytes

    old = os.umask(0o022)
    try:
        atomic_write_bytes(tmp_path / "a.bin", b"1")
        assert (tmp_path / "a.bin").stat().st_mode & 0o777 == 0o644
        os.umask(0o077)
        atomic_write_bytes(tmp_path / "a.bin", b"2")  # an overwrite gets the umask too
        assert (tmp_path / "a.bin").stat().st_mode & 0o777 == 0o600
    finally:
        os.umask(old)
    target = tmp_path / "target.bin"
    target.write_bytes(b"old")
    (tmp_path / "link.bin").symlink_to(target)
    atomic_write_bytes(tmp_path / "link.bin", b"new")
    assert (tmp_path / "link.bin").is_symlink() and target.read_bytes() == b"new"
    # A temp file of a killed writer (its pid gone) is removed by the next write of the same target.
    dead = 2**22 + 12345
    stale = tmp_path / f".a.bin.{dead}.x1y2{TMP_SUFFIX}"
    stale.write_bytes(b"partial")
    other = tmp_path / f".b.bin.{dead}.x1y2{TMP_SUFFIX}"
    other.write_bytes(b"partial")
    atomic_write_bytes(tmp_path / "a.bin", b"3")
    assert not stale.exists() and other.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".a.bin")] == []


def test_a_failed_write_leaves_nothing(tmp_path, monkeypatch):
    from jaxbody.data import atomic

    def fail(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic.os, "replace", fail)
    with pytest.raises(OSError, match="cannot write .*No space left"):
        atomic.atomic_write_bytes(tmp_path / "x.bin", b"data")
    assert list(tmp_path.iterdir()) == []


def test_measure_uses_the_definition_of_the_sex_it_is_told(body_files, capsys):
    """`jaxbody measure --sex` picks that sex's shipped definition (each carried from the release's mean of the
    sex): the values are that definition's, and the two sexes' differ on the same body."""
    from jaxbody.data.mesh_io import read_mesh
    from jaxbody.measurements import MEASUREMENT_NAMES, load_definition, measure

    d, _ = body_files
    v, _ = read_mesh(d / "ok.obj")
    got = {}
    for sex in ("female", "male"):
        rc, out, _ = cli(capsys, "measure", d / "ok.obj", "--sex", sex, "--json")
        assert rc == 0
        got[sex] = json.loads(out)
        want = np.asarray(measure(load_definition("anny", sex=sex), np.asarray(v, np.float32)))
        for k, w in zip(MEASUREMENT_NAMES, want):
            assert got[sex][k] == pytest.approx(float(w), abs=0.15), (sex, k)
    rc, out, _ = cli(capsys, "measure", d / "ok.obj", "--json")
    assert json.loads(out) == got["female"]  # the default, as the help says
    assert abs(got["female"]["natural_waist_rise"] - got["male"]["natural_waist_rise"]) > 5.0
