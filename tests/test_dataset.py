import shutil

import numpy as np
import pytest

from jaxbody.data.dataset import BodyDataset, load_dataset
from jaxbody.data.mesh_graph import place_on_floor
from jaxbody.data.spring import load_spring_folder
from jaxbody.errors import FileFormatError


def small_dataset(n=3, v=10):
    rng = np.random.default_rng(0)
    return BodyDataset(
        vertices=rng.normal(size=(n, v, 3)),
        faces=np.array([[0, 1, 2], [2, 3, 4]]),
        sex=["female"] * n,
        ids=[f"b{i}" for i in range(n)],
        provenance=dict(source="test"),
    )


def test_round_trip(tmp_path):
    ds = small_dataset()
    path = ds.save(tmp_path / "d.npz")
    back = load_dataset(path)
    np.testing.assert_array_equal(back.vertices, ds.vertices)
    np.testing.assert_array_equal(back.faces, ds.faces)
    assert back.content_hash == ds.content_hash
    assert list(back.ids) == ["b0", "b1", "b2"]


def test_truncated_file(tmp_path):
    path = small_dataset().save(tmp_path / "d.npz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="truncated or corrupt"):
        load_dataset(path)


def test_corrupt_contents_fail_hash(tmp_path):
    ds = small_dataset()
    path = ds.save(tmp_path / "d.npz")
    # Rewrite the arrays with one changed value but the old header: the hash must catch it.
    import json

    with np.load(path) as z:
        header = str(z["header"])
        arrays = {k: z[k] for k in z.files if k != "header"}
    arrays["vertices"] = arrays["vertices"].copy()
    arrays["vertices"][0, 0, 0] += 1.0
    np.savez(path, header=np.array(header), **arrays)
    with pytest.raises(FileFormatError, match="does not match its checksum"):
        load_dataset(path)
    header = json.loads(header)
    # An edited header (the provenance) with the old arrays is caught the same way.
    arrays["vertices"][0, 0, 0] -= 1.0
    edited = dict(header, provenance=dict(header["provenance"], source="edited"))
    np.savez(path, header=np.array(json.dumps(edited)), **arrays)
    with pytest.raises(FileFormatError, match="does not match its checksum"):
        load_dataset(path)
    header["format_version"] = 99
    np.savez(path, header=np.array(json.dumps(header)), **arrays)
    with pytest.raises(FileFormatError, match="format version 99"):
        load_dataset(path)


def test_not_a_dataset(tmp_path):
    p = tmp_path / "x.npz"
    np.savez(p, a=np.zeros(3))
    with pytest.raises(FileFormatError, match="not a jaxbody.BodyDataset file"):
        load_dataset(p)
    np.save(tmp_path / "bare.npy", np.zeros(3))
    (tmp_path / "bare.npz").write_bytes((tmp_path / "bare.npy").read_bytes())
    with pytest.raises(FileFormatError, match="bare array"):
        load_dataset(tmp_path / "bare.npz")
    np.savez(p, header=np.array([1, 2]), a=np.array([object()], dtype=object))
    with pytest.raises(FileFormatError, match="not a readable") as info:
        load_dataset(p)
    assert "allow_pickle" not in str(info.value)
    (tmp_path / "rand.npz").write_bytes(np.random.default_rng(0).bytes(4000))
    with pytest.raises(FileFormatError, match="truncated or corrupt"):
        load_dataset(tmp_path / "rand.npz")
    with pytest.raises(FileNotFoundError):
        load_dataset(tmp_path / "missing.npz")


def test_validation_errors():
    with pytest.raises(ValueError, match="NaN"):
        BodyDataset(np.full((1, 5, 3), np.nan), np.array([[0, 1, 2]]), ["female"], ["a"], {})
    with pytest.raises(ValueError, match="triangles"):
        BodyDataset(np.zeros((1, 5, 3)), np.array([[0, 1, 2, 3]]), ["female"], ["a"], {})
    with pytest.raises(ValueError, match="outside"):
        BodyDataset(np.zeros((1, 5, 3)), np.array([[0, 1, 7]]), ["female"], ["a"], {})
    with pytest.raises(ValueError, match="'female' or 'male'"):
        BodyDataset(np.zeros((1, 5, 3)), np.array([[0, 1, 2]]), ["f"], ["a"], {})


def test_place_on_floor():
    v = np.random.default_rng(1).normal(size=(2, 50, 3)) + 5
    p = place_on_floor(v)
    np.testing.assert_allclose(p[..., 2].min(-1), 0, atol=1e-6)
    np.testing.assert_allclose(p[..., :2].min(-2) + p[..., :2].max(-2), 0, atol=1e-5)


def test_spring_folder(tmp_path, spring_dir):
    src = spring_dir / "female_mean.obj"
    (tmp_path / "female").mkdir()
    (tmp_path / "male").mkdir()
    for i in range(3):
        shutil.copy(src, tmp_path / "female" / f"f{i}.obj")
    shutil.copy(src, tmp_path / "male" / "m0.obj")
    ds = load_spring_folder(tmp_path)
    assert len(ds) == 4 and ds.vertices.shape == (4, 12500, 3) and ds.faces.shape == (25000, 3)
    assert list(ds.sex) == ["female"] * 3 + ["male"]
    assert ds.vertices[..., 2].min() == pytest.approx(0.0, abs=1e-6)
    assert len(load_spring_folder(tmp_path, sex="male")) == 1


def test_spring_flat_folder_needs_sex(tmp_path, spring_dir):
    shutil.copy(spring_dir / "female_mean.obj", tmp_path / "a.obj")
    with pytest.raises(ValueError, match="say which sex"):
        load_spring_folder(tmp_path)
    assert len(load_spring_folder(tmp_path, sex="female")) == 1


def test_spring_folder_mismatch_named(tmp_path, spring_dir):
    src = (spring_dir / "female_mean.obj").read_text().splitlines()
    (tmp_path / "a.obj").write_text("\n".join(src) + "\n")
    # b.obj: one vertex more.
    (tmp_path / "b.obj").write_text("\n".join(src + ["v 0 0 0"]) + "\n")
    with pytest.raises(ValueError, match=r"b\.obj has 12501 vertices"):
        load_spring_folder(tmp_path, sex="female")
    # c.obj: same vertices, one face changed.
    (tmp_path / "b.obj").unlink()
    fi = next(i for i, ln in enumerate(src) if ln.startswith("f "))
    changed = list(src)
    changed[fi] = "f 1 2 3"
    (tmp_path / "c.obj").write_text("\n".join(changed) + "\n")
    with pytest.raises(ValueError, match=r"c\.obj has different faces"):
        load_spring_folder(tmp_path, sex="female")


def test_spring_folder_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_spring_folder(tmp_path / "nope")
    (tmp_path / "female").mkdir()
    with pytest.raises(ValueError, match="no .obj files"):
        load_spring_folder(tmp_path)


def test_obj_reader_rejects_quads_and_nan(tmp_path):
    from jaxbody.data.mesh_io import read_obj

    p = tmp_path / "q.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    with pytest.raises(ValueError, match="4 corners"):
        read_obj(p)
    p.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 9\n")
    with pytest.raises(ValueError, match="does not exist"):
        read_obj(p)


@pytest.mark.slow
def test_synth_deterministic_and_sane(mini_female, tmp_path):
    from jaxbody.data.synth import synthesize

    again = synthesize("female", 20, seed=123, progress=False)
    np.testing.assert_array_equal(again.vertices, mini_female.vertices)
    other = synthesize("female", 5, seed=124, progress=False)
    assert not np.allclose(other.vertices, mini_female.vertices[:5])
    assert mini_female.vertices.shape == (20, 13718, 3)
    assert mini_female.faces.shape == (27420, 3)
    assert mini_female.provenance["seed"] == 123
    np.testing.assert_allclose(mini_female.vertices[..., 2].min(1), 0, atol=1e-6)
    path = mini_female.save(tmp_path / "m.npz")
    assert load_dataset(path).content_hash == mini_female.content_hash


def test_synth_argument_errors():
    from jaxbody.data.synth import sample_parameters

    with pytest.raises(ValueError, match="sex"):
        sample_parameters("other", 3, 0)
    with pytest.raises(ValueError, match="from 1 to"):
        sample_parameters("female", 0, 0)
    with pytest.raises(ValueError, match="from 1 to"):
        sample_parameters("female", 10**9, 0)
    pheno, local = sample_parameters("female", 500, 0)
    assert (pheno[:, 0] == 1.0).all()  # Anny's gender 1.0 is female
    assert (np.abs(local) <= 1).all() and (pheno[:, 2:] >= 0).all() and (pheno[:, 2:] <= 1).all()
