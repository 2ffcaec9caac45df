"""Batch jobs on a local Ray cluster (jaxbody.batch): scans and tables of people, resumable, failures listed."""

import csv
import json
import logging
import sys
import warnings

import numpy as np
import pytest

from jaxbody.batch import scan_inputs, table_rows
from jaxbody.cli import main


@pytest.fixture
def callers_ray():
    """A Ray started by the caller before jaxbody runs, as in a notebook: jaxbody uses it and leaves it running
    (checked after the test). It stays up for the module's later tests, so their workers are warm."""
    ray = pytest.importorskip("ray")
    from jaxbody.compilation_cache import environment

    if not ray.is_initialized():  # its workers given jaxbody's compilation cache as the README tells a user
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING,
                 runtime_env={"env_vars": environment()})
    yield ray
    assert ray.is_initialized(), "jaxbody shut down a Ray it did not start"


@pytest.fixture(scope="module", autouse=True)
def _no_ray_after_this_module():
    # callers_ray's Ray outlives its tests on purpose; the modules after this one must not inherit its workers.
    yield
    if "ray" in sys.modules and sys.modules["ray"].is_initialized():
        sys.modules["ray"].shutdown()


def test_scan_inputs(tmp_path):
    for name in ("a.ply", "b.xyz", "c.obj", "notes.md"):
        (tmp_path / name).write_text("x")
    assert [p.name for p in scan_inputs(str(tmp_path))] == ["a.ply", "b.xyz", "c.obj"]
    assert [p.name for p in scan_inputs(str(tmp_path / "*.ply"))] == ["a.ply"]
    (tmp_path / "list.txt").write_text("# scans\na.ply\n\n" + str(tmp_path / "c.obj") + "\n")
    assert [p.name for p in scan_inputs(str(tmp_path / "list.txt"))] == ["a.ply", "c.obj"]
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "a.obj").write_text("x")
    with pytest.raises(ValueError, match="share the names"):
        scan_inputs(str(tmp_path / "**" / "a.*"))
    with pytest.raises(ValueError, match="names no scan files"):
        scan_inputs(str(tmp_path / "*.stl"))
    with pytest.raises(ValueError, match="not a folder"):
        scan_inputs(str(tmp_path / "a.ply"))


def test_table_rows(tmp_path):
    (tmp_path / "p.csv").write_text("id,height,weight,chest\nanna,1650,60,\n,1700,,950\n")
    assert table_rows(tmp_path / "p.csv") == [("anna", {"height": 1650.0, "weight": 60.0}),
                                               ("row-000002", {"height": 1700.0, "chest": 950.0})]
    for text, message in (("id,hat\nx,3\n", "unknown measurement 'hat'"), ("height\nabc\n", "not a number"),
                          ("id,height\n../x,1650\n", "cannot name a file"), ("height\n", "no rows")):
        (tmp_path / "bad.csv").write_text(text)
        with pytest.raises(ValueError, match=message):
            table_rows(tmp_path / "bad.csv")
    with pytest.raises(FileNotFoundError):
        table_rows(tmp_path / "none.csv")


def test_batch_needs_an_output_folder(tmp_path, mini_model_path, capsys):
    (tmp_path / "a.ply").write_text("x")
    assert main(["fit-scan", str(tmp_path), "--model", str(mini_model_path)]) == 2
    assert "--out-dir" in capsys.readouterr().err
    assert main(["reshape", "--model", str(mini_model_path)]) == 2
    assert "give measurements" in capsys.readouterr().err
    assert main(["reshape", "height=165cm", "--table", str(tmp_path / "p.csv")]) == 2
    assert "not both" in capsys.readouterr().err


@pytest.mark.slow
def test_people_on_ray(tmp_path, mini_model, mini_model_path, capsys):
    ray = pytest.importorskip("ray")

    if ray.is_initialized():  # the command line's case: no Ray before the call, and none left after it
        ray.shutdown()
    table = tmp_path / "people.csv"
    table.write_text("id,height,weight\nann,1600,55\nbea,1700,70\nbad,1650,-10\ncid,1750,\n")
    out = tmp_path / "bodies"
    argv = ["reshape", "--table", str(table), "--model", str(mini_model_path), "--out-dir", str(out), "--workers", "1"]
    assert main(argv) == 3 and not ray.is_initialized()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["succeeded"] == 3 and [f["input"] for f in summary["failed"]] == ["bad"]
    assert "positive" in summary["failed"][0]["error"]
    # Refused before Ray started, said once on stderr; the good rows ran.
    assert "1 of 4 rows refused: row 3 (bad): weight = -10 kg" in capsys.readouterr().err
    with open(out / "people.csv", newline="") as fh:
        combined = list(csv.DictReader(fh))
    assert [r["id"] for r in combined] == ["ann", "bea", "bad", "cid"]
    assert combined[0]["mesh"] == "ann.obj" and float(combined[0]["height_mm"]) == pytest.approx(
        ann_height := json.loads((out / "ann.json").read_text())["measured"]["height"], abs=0.01)
    assert ann_height > 0 and combined[2]["mesh"] == "" and "positive" in combined[2]["error"]
    ann = json.loads((out / "ann.json").read_text())
    want = mini_model.reshape({"height": 1600.0, "weight": 55.0})
    assert ann["measured"]["height"] == pytest.approx(want.measured["height"], abs=1e-3)
    assert (out / "cid.obj").exists() and not (out / "bad.obj").exists()
    assert main(argv) == 3 and json.loads((out / "summary.json").read_text())["skipped"] == 3
    imputed = tmp_path / "imputed"
    assert main(["impute", "--table", str(table), "--model", str(mini_model_path), "--out-dir", str(imputed)]) == 3
    cid = json.loads((imputed / "cid.json").read_text())
    assert cid["imputed"]["height"] == 1750.0 and cid["imputed"]["weight"] > 0
    capsys.readouterr()


@pytest.mark.slow
def test_scans_on_ray_resume_and_report_failures(tmp_path, mini_model, mini_model_path, capsys, callers_ray):
    import trimesh

    scans, out = tmp_path / "scans", tmp_path / "fits"
    scans.mkdir()
    rng = np.random.default_rng(0)
    for i, height in enumerate((1600.0, 1720.0)):
        body = mini_model.reshape({"height": height, "weight": 62.0})
        pts = trimesh.Trimesh(np.asarray(body.vertices, np.float64), np.asarray(body.faces),
                              process=False).sample(4000, seed=i) + rng.normal(0, 0.002, (4000, 3))
        np.savetxt(scans / f"person{i}.xyz", pts)
    (scans / "broken.ply").write_bytes(rng.bytes(2000))
    argv = ["fit-scan", str(scans), "--model", str(mini_model_path), "--out-dir", str(out)]
    with pytest.warns(UserWarning, match="Ray already runs in this process: .* workers given are ignored"):
        assert main(argv + ["--workers", "2"]) == 3  # one scan failed, the others were fitted
    captured = capsys.readouterr()
    assert "1 failed" in captured.err and "2 done" in captured.out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["succeeded"] == 2 and summary["per_hour"] > 0
    (failed,) = summary["failed"]
    assert failed["input"].endswith("broken.ply") and "could not be read" in failed["error"]
    from jaxbody.data.mesh_io import read_scan
    from jaxbody.inverse.fit import fit_scan

    for i, height in enumerate((1600.0, 1720.0)):
        fit = json.loads((out / f"person{i}.json").read_text())
        assert (out / f"person{i}.obj").stat().st_size > 0
        if i == 0:  # a Ray worker answers as the fit called here does: the batch adds nothing to it
            direct = fit_scan(mini_model, read_scan(scans / "person0.xyz")[0])
            for name, value in direct.measurements.items():
                assert fit["measurements"][name] == pytest.approx(value, abs=0.05), name
        assert abs(fit["measurements"]["height"] - height) < 10  # the scanned body's own height, as asked
    before = (out / "person0.json").stat().st_mtime_ns
    assert main(argv) == 3  # resumed: the two fitted scans are skipped, the broken one fails again
    summary = json.loads((out / "summary.json").read_text())
    assert summary["skipped"] == 2 and summary["succeeded"] == 0 and len(summary["failed"]) == 1
    assert (out / "person0.json").stat().st_mtime_ns == before
    assert not list(out.glob(".*jaxbody-tmp"))


def test_a_table_in_another_unit_is_refused_before_ray_starts_naming_its_rows_and_the_unit(tmp_path, mini_model_path,
                                                                                           capsys):
    table = tmp_path / "cm.csv"
    table.write_text("id,height,weight,chest\n" + "".join(f"p{i},{160 + i},{60 + i},{90 + i}\n" for i in range(12)))
    out = tmp_path / "never"
    argv = ["reshape", "--table", str(table), "--model", str(mini_model_path), "--out-dir", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "12 of 12 rows refused: row 1 (p0): height = 160 mm is outside the plausible range" in err
    assert "; ..." in err and "row 11" not in err  # the first ten listed
    assert "Most of them look like cm: name the unit in the columns (height_cm, 'chest (cm)') or give --units cm" in err
    assert "nothing was run" in err and not out.exists()
    # The same table with its unit named: read in cm (checked, not run here: the units reach the rows).
    from jaxbody.batch import table_rows

    assert table_rows(table, units=("cm",))[0] == ("p0", {"height": 1600.0, "weight": 60.0, "chest": 900.0})


@pytest.mark.slow  # 25 s: Ray workers writing rigged GLBs
def test_a_table_written_as_rigged_glbs_in_a_pose(tmp_path, mini_model, mini_model_path, capsys, callers_ray):
    from jaxbody.data.rig import load_rig
    from jaxbody.deformation.named_poses import posed
    from jaxbody.online.export import body_bytes

    table = tmp_path / "people.csv"
    table.write_text("id,height,weight\nann,1600,55\n")
    out = tmp_path / "bodies"
    argv = ["reshape", "--table", str(table), "--model", str(mini_model_path), "--out-dir", str(out), "--mesh-format",
            "glb", "--pose", "t"]
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # the caller's Ray, no workers asked for: nothing to warn of
        assert main(argv) == 0
    with open(out / "people.csv", newline="") as fh:
        assert next(csv.DictReader(fh))["mesh"] == "ann.glb"
    record = json.loads((out / "ann.json").read_text())
    assert record["pose"] == "t" and record["measured_in_pose"] == "a"
    body = mini_model.reshape({"height": 1600.0, "weight": 55.0})
    assert (out / "ann.glb").read_bytes() == body_bytes(body.vertices, body.faces, "glb", pose="t")
    assert np.ptp(np.asarray(posed(load_rig(), body.vertices, "t"))[:, 0]) > np.ptp(body.vertices[:, 0]) + 0.1
    with pytest.raises(ValueError, match="pose 'T'"):
        from jaxbody.batch import run_table

        run_table(table, tmp_path / "x", mini_model_path, kind="reshape", sex="female", pose="T")
    capsys.readouterr()


@pytest.mark.slow
def test_a_batch_for_another_cluster_is_refused_while_the_callers_ray_runs(tmp_path, mini_model_path, callers_ray):
    from jaxbody.batch import run_table

    table = tmp_path / "people.csv"
    table.write_text("id,height,weight\nann,1600,55\n")
    with pytest.raises(ValueError, match="Ray already runs in this process: a batch on 'ray://elsewhere:10001' needs "
                                         "ray.shutdown\\(\\) first"):
        run_table(table, tmp_path / "out", mini_model_path, kind="impute", sex="female", address="ray://elsewhere:10001",
                  progress=False)
    assert not (tmp_path / "out" / "ann.json").exists()


def test_a_worker_reads_a_model_rewritten_at_its_path_again(tmp_path, mini_model_path):
    import os
    import shutil

    from jaxbody.batch import _model

    path = tmp_path / "model.npz"
    shutil.copyfile(mini_model_path, path)
    first = _model(str(path), "female")
    assert _model(str(path), "female") is first  # loaded once while the file stays as it was
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))  # rewritten (jaxbody train writes in place)
    again = _model(str(path), "female")
    assert again is not first and _model(str(path), "female") is again
