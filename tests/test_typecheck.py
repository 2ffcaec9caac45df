"""The public API's jaxtyping annotations, checked at run time (jaxtyping's import hook with beartype).

The hook must be installed before jaxbody's modules are imported, so the checks run in a fresh interpreter: it
loads the mini model and calls the public functions; a call whose arguments or return value do not match their
annotated types and shapes fails it.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

SCRIPT = """
import warnings
import numpy as np
from jaxtyping import install_import_hook

with install_import_hook(["jaxbody.measurements", "jaxbody.model", "jaxbody.online", "jaxbody.data.mesh_graph"],
                         "beartype.beartype"):
    import jaxbody
    from jaxbody.measurements.measure import measure, measure_batch
    from jaxbody.model.file import load_model
    from jaxbody.online.exact import exact_vertices
    from jaxbody.online.reshape import reshape

model = load_model({path!r})
body = reshape(model, {{"height": 1650.0, "weight": 60.0}})
batch = reshape(model, {{"height": np.array([1600.0, 1700.0]), "weight": np.array([55.0, 70.0])}})
assert batch.vertices.shape == (2, model.n_vertices, 3)
exact = reshape(model, {{"height": 1650.0, "weight": 60.0}}, exact=True)
result = exact_vertices(model, np.asarray(model.test_measurements[:3]), throw=False)
filled = model.imputer.impute({{"height": 1650.0}}, check=False).as_dict()
m = measure(model.definition, np.asarray(body.vertices))
mb = measure_batch(model.definition, batch.vertices)
assert m.shape == (19,) and mb.shape == (2, 19)
# A wrong shape is caught by the annotations, not deep inside JAX.
try:
    exact_vertices(model, np.zeros((3, 7), np.float32))
except Exception as e:
    print("refused:", type(e).__name__)
print("typechecked")
"""


@pytest.mark.slow
def test_public_api_matches_its_annotations(mini_model_path):
    out = subprocess.run([sys.executable, "-c", SCRIPT.format(path=str(mini_model_path))], capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "typechecked" in out.stdout and "refused:" in out.stdout
