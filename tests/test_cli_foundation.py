import json

import numpy as np
import pytest

from jaxbody.cli import main


def test_measure_json_spring(spring_dir, capsys):
    rc = main(["measure", str(spring_dir / "female_mean.obj"), "--definition",
               str(spring_dir / "body_control_points.txt"), "--json"])
    assert rc == 0
    values = json.loads(capsys.readouterr().out)
    assert len(values) == 19
    assert values["height"] == pytest.approx(1631.6, abs=0.1)
    assert values["chest"] == pytest.approx(979.2, abs=0.1)


def test_measure_errors(tmp_path, spring_dir, capsys):
    assert main(["measure", str(tmp_path / "none.obj")]) == 2
    assert "no mesh file" in capsys.readouterr().err
    # A SPRING mesh measured with the Anny definition: vertex count mismatch, clear error.
    assert main(["measure", str(spring_dir / "female_mean.obj"), "--definition", "anny"]) == 2
    assert "13718" in capsys.readouterr().err
    bad = tmp_path / "nan.obj"
    bad.write_text("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert main(["measure", str(bad)]) == 2
    assert "NaN" in capsys.readouterr().err


@pytest.mark.slow
def test_synth_cli(tmp_path, capsys):
    out = tmp_path / "pop.npz"
    assert main(["synth", "--sex", "male", "--n", "3", "--seed", "5", "-o", str(out), "--quiet"]) == 0
    from jaxbody.data.dataset import load_dataset

    ds = load_dataset(out)
    assert len(ds) == 3 and list(ds.sex) == ["male"] * 3
    assert np.all(ds.parameters[:, 0] == 0.0)  # Anny's gender 0.0 is male
    assert main(["synth", "--sex", "male", "--n", "3", "-o", str(tmp_path / "pop.txt")]) == 2


def test_cli_turns_errors_into_one_line(monkeypatch, capsys, tmp_path):
    """A solve that does not converge exits 3 with one line on stderr; a file error exits 2; no traceback."""
    import jaxbody.measurements.loading as loading
    from jaxbody.errors import ConvergenceError

    def failing(*args, **kwargs):
        raise ConvergenceError("vertex solve", 1e-2, 1e-4)

    monkeypatch.setattr(loading, "read_definition", failing)
    mesh = tmp_path / "m.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert main(["measure", str(mesh)]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "vertex solve did not converge" in err and "Traceback" not in err
    assert main(["measure", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert main(["reshape", "height=170cm", "-o", str(mesh / "x.obj")]) == 2  # parent is a file: refused early
    assert "is a file, not a folder" in capsys.readouterr().err
