"""Derive the shipped SPRING triangles, ``jaxbody/data/spring_faces.npz``, from the release's mean meshes.

The SPRING topology's 25 000 triangles (0-based vertex indices, 12 500
vertices) as the release's ``female_mean.obj`` and ``male_mean.obj`` list
them (MIT, (c) 2019 Yanhong Zeng; both list the same triangles, checked
here). With the shipped correspondence (``anny_to_spring.npz``) they let a
body be written on the release's topology (``jaxbody.data.output_topology``)
and a SPRING mesh's triangles be checked before it is measured (``jaxbody.data.faces``);
no vertex position of the release is shipped.

    python tools/derive_spring_faces.py [--spring-dir ../shared/spring]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main():
    from jaxbody.data.container import write_container
    from jaxbody.data.faces import FORMAT, FORMAT_VERSION
    from jaxbody.data.mesh_io import read_obj
    from jaxbody.data.output_topology import SPRING_FACES

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spring-dir", default=str(ROOT.parent / "shared" / "spring"))
    spring = Path(ap.parse_args().spring_dir)
    faces = [read_obj(spring / f"{sex}_mean.obj")[1] for sex in ("female", "male")]
    if not np.array_equal(*faces):
        raise SystemExit("the release's two mean meshes list different triangles: which topology is SPRING's?")
    header = dict(topology="spring", n_vertices=12500, derived_by="tools/derive_spring_faces.py",
                  source="the triangles of the mean meshes of the SPRING release of Zeng, Fu and Chao "
                         "(MIT, (c) 2019 Yanhong Zeng)")
    write_container(SPRING_FACES, FORMAT, FORMAT_VERSION, header, {"faces": faces[0].astype(np.int32)},
                    compress=True)
    print(f"wrote {SPRING_FACES} ({len(faces[0])} triangles)")


if __name__ == "__main__":
    main()
