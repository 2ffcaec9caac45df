"""Shared fixtures.

The SPRING reference files live beside a checkout in ../shared (CI has them); a
user's clone does not, and the tests that need them skip with the reason. The
numeric oracles also run on meshes built here (a cylinder, an icosphere).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "spring"


def pytest_configure(config):
    # The command line's tests turn jaxbody's persistent compilation cache on for the rest of the process
    # (jaxbody.compilation_cache.enable sets a process-wide JAX option); on from the start, every test compiles
    # alike in whatever order the tests run, and a rerun reads the solves the last run compiled.
    from jaxbody.compilation_cache import enable

    enable()


@pytest.fixture(scope="session")
def spring_dir() -> Path:
    if not (SHARED / "female_mean.obj").exists():
        pytest.skip(f"needs the SPRING reference files of ../shared, not found at {SHARED}")
    return SHARED


@pytest.fixture(scope="session")
def spring_mean(spring_dir):
    from jaxbody.data.mesh_io import read_obj

    return read_obj(spring_dir / "female_mean.obj")


@pytest.fixture(scope="session")
def mini_female():
    """A small synthesized Anny population (needs the anny extra)."""
    from jaxbody.data.synth import synthesize

    return synthesize("female", 20, seed=123, progress=False)


def quick_dataset(sex: str):
    """The bodies the mini model (config "quick") of that sex was trained on, rebuilt."""
    from jaxbody.training.pipeline import config_dataset, load_config

    return config_dataset(load_config("quick"), sex, progress=False)[0]


def icosphere(subdivisions=3, radius=0.3):
    """A closed triangulated sphere (V, 3), (F, 3), outward faces, centred at z = radius."""
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(m.vertices) + [0.0, 0.0, radius], np.asarray(m.faces)


def cylinder(radius=0.1, height=1.0, n=64, rings=8):
    """A closed triangulated cylinder (V, 3), (F, 3) with outward faces."""
    theta = np.linspace(0, 2 * np.pi, n, endpoint=False)
    zs = np.linspace(0, height, rings)
    ring = np.stack([radius * np.cos(theta), radius * np.sin(theta)], 1)
    v = np.concatenate([np.column_stack([ring, np.full(n, z)]) for z in zs])
    f = []
    for r in range(rings - 1):
        for i in range(n):
            a, b = r * n + i, r * n + (i + 1) % n
            c, d = a + n, b + n
            f += [(a, b, d), (a, d, c)]
    v = np.concatenate([v, [[0, 0, 0], [0, 0, height]]])
    bot, top = len(v) - 2, len(v) - 1
    for i in range(n):
        f.append((bot, (i + 1) % n, i))
        f.append((top, (rings - 1) * n + i, (rings - 1) * n + (i + 1) % n))
    return v, np.array(f)


@pytest.fixture(scope="session")
def mini_model_path(tmp_path_factory):
    """Models trained on 40 synthesized bodies per sex, written as model-<sex>.npz; returns the female one."""
    from jaxbody.training.pipeline import train_from_config

    out = tmp_path_factory.mktemp("model")
    path, _ = train_from_config("quick", out, progress=False, log=lambda *a: None)
    return path


@pytest.fixture(scope="session")
def mini_model(mini_model_path):
    from jaxbody.model.file import load_model

    return load_model(mini_model_path)


def rewritten_container(src, dst, edit):
    """A copy of a jaxbody container with ``edit(header, arrays)`` applied and the checksum recomputed (a
    well-formed lie, as a hostile or careless user could write one). Returns dst."""
    import io
    import json

    from jaxbody.data.container import digest

    with np.load(src) as z:
        header = json.loads(str(z["header"]))
        arrays = {k: z[k] for k in z.files if k != "header"}
    edit(header, arrays)
    header["sha256"] = digest(arrays, header)
    buf = io.BytesIO()
    np.savez(buf, header=np.array(json.dumps(header)), **arrays)
    Path(dst).write_bytes(buf.getvalue())
    return dst
