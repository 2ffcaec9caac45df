"""Write Anny's face list as package data (``jaxbody/data/anny_faces.npz``), for the mesh checks.

    python tools/derive_anny_topology.py

``jaxbody measure`` checks that a mesh is an Anny body with its vertices in
order, and gives an STL (which stores no vertex numbering) its numbering back
from the order of its triangles (:mod:`jaxbody.data.topology`); both need the
topology's faces without building Anny. The faces are Anny's triangulated
topology (``anny``, NAVER, Apache-2.0, CC0 assets), as every jaxbody dataset
and model holds them.
"""

from __future__ import annotations

import hashlib
from importlib import resources
from pathlib import Path

import numpy as np

from jaxbody.data.container import write_container
from jaxbody.data.faces import FORMAT, FORMAT_VERSION
from jaxbody.data.synth import anny_faces


def main() -> None:
    faces = anny_faces().astype(np.int32)
    path = Path(str(resources.files("jaxbody.data") / "anny_faces.npz"))
    header = dict(topology="anny", n_vertices=int(faces.max()) + 1,
                  source="anny (NAVER, Apache-2.0, CC0 assets): get_triangular_faces() of its default topology",
                  faces_sha256=hashlib.sha256(faces.tobytes()).hexdigest())
    write_container(path, FORMAT, FORMAT_VERSION, header, {"faces": faces}, compress=True)
    print(f"wrote {path}: {len(faces)} faces of {header['n_vertices']} vertices")


if __name__ == "__main__":
    main()
