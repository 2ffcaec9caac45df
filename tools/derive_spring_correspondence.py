"""Derive the shipped Anny -> SPRING correspondence, ``jaxbody/data/anny_to_spring.npz``.

Every vertex of the SPRING topology (the release's mean female,
``../shared/spring/female_mean.obj``, MIT, (c) 2019 Yanhong Zeng) becomes a
fixed place on Anny's surface, so that any Anny body can be written as a
SPRING-topology mesh (:mod:`jaxbody.data.retopology`). Two registrations of
Anny to the mean female give the places:

- the conformed one of ``tools/derive_anny_definition.py`` (the shipped
  ``tests/data/spring_mean_on_anny.npz``): Anny's surface laid onto SPRING's
  within a millimetre, but crushed on the forearms, where SPRING's mean holds
  its elbows bent and the fit then turned a whole arm about its shoulder only
  (it bends the elbows now, :mod:`jaxbody.inverse.skeleton`; the shipped file
  is from before);
- an unconformed fit (the model's body space only, no crushed triangles,
  about 10 mm from SPRING's surface), computed here.

SPRING's arm parts (upper arm, forearm, hand, from ``body_part.obj``'s
colours) hang from the second, the rest of the body from the first, with the
shares smoothed over the mesh edges so the shoulders blend without a seam.
Both layers give back the SPRING mean exactly on their own registered body.

Like the definition's derivation, the unconformed fit depends on the cached
default female model; the shipped file is what the benchmarks use, so rerun
this only to rederive it on purpose.

    python tools/derive_spring_correspondence.py [--spring-dir ../shared/spring]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SMOOTHING = 20  # rounds of neighbour averaging of the layer shares (about 20 edges, 15 cm on SPRING's arms)


def main():
    import jax.numpy as jnp
    import scipy.sparse as sp
    import trimesh

    from jaxbody.data import synth
    from jaxbody.data.mesh_graph import edges, laplacian, largest_part, vertex_normals
    from jaxbody.data.mesh_io import read_obj
    from jaxbody.data.retopology import blend, carry_bodies, save_correspondence, surface_correspondence
    from jaxbody.inverse.fit import fit_scan
    from jaxbody.model.file import load_model
    from jaxbody.training.body_parts import PART_NAMES, spring_vertex_parts

    ap = argparse.ArgumentParser()
    ap.add_argument("--spring-dir", default=str(ROOT.parent / "shared" / "spring"))
    args = ap.parse_args()
    spring = Path(args.spring_dir)
    if not (spring / "female_mean.obj").exists():
        raise SystemExit(f"no SPRING mean female at {spring}: pass --spring-dir")
    sv, sf = read_obj(spring / "female_mean.obj")
    conformed = np.load(ROOT / "tests" / "data" / "spring_mean_on_anny.npz")["vertices"].astype(np.float64)
    model = load_model(sex="female")
    pts = trimesh.sample.sample_surface(trimesh.Trimesh(sv, sf, process=False), 30000, seed=0)[0]
    t0 = time.perf_counter()
    fit = fit_scan(model, pts, method="local_all", seed=0, conform_surface=False)
    print(f"unconformed registration: residual {fit.residual_mm:.1f} mm RMS ({time.perf_counter() - t0:.0f} s)")

    faces = synth.anny_faces()
    outer = largest_part(faces, len(conformed))
    outer_faces = faces[outer[faces].all(1)]
    normals = vertex_normals(sv, sf)
    layers = [surface_correspondence(sv, conformed, outer_faces, normals=normals),
              surface_correspondence(sv, fit.vertices, outer_faces, normals=normals)]
    parts = spring_vertex_parts(spring / "body_part.obj")
    kind = np.where(parts < 4, parts, 4 + (parts - 4) // 2)  # the 16 parts' 10 kinds (limbs: two sides)
    on_arm = np.isin(kind, [PART_NAMES.index(k) for k in ("upper_arm", "forearm", "hand")])
    share = (~on_arm).astype(np.float64)
    lap = laplacian(sf, len(sv))
    deg = lap.diagonal()
    adjacency = sp.diags(deg) - lap
    for _ in range(SMOOTHING):
        share = (adjacency @ share) / deg
    corr = blend(layers, np.stack([share, 1 - share]))

    e = edges(sf, len(sv))
    rest = np.linalg.norm(sv[e[:, 0]] - sv[e[:, 1]], axis=1)
    mean_body = np.asarray(carry_bodies(corr, jnp.asarray(synth.mean_body("female"), jnp.float32)))
    stretch = np.linalg.norm(mean_body[e[:, 0]] - mean_body[e[:, 1]], axis=1) / rest
    single = np.asarray(carry_bodies(layers[0], jnp.asarray(synth.mean_body("female"), jnp.float32)))
    stretch0 = np.linalg.norm(single[e[:, 0]] - single[e[:, 1]], axis=1) / rest
    for name, layer, body in (("conformed", layers[0], conformed), ("unconformed", layers[1], fit.vertices)):
        back = np.asarray(carry_bodies(layer, jnp.asarray(body, jnp.float32)))
        print(f"{name} layer on its own registered body: {1000 * np.abs(back - sv).max():.3f} mm max from SPRING's "
              f"mean; offsets {1000 * np.median(np.linalg.norm(np.asarray(layer.offsets), axis=-1)):.1f} mm median")
    print(f"{on_arm.mean():.1%} of SPRING's vertices on the arms")
    print(f"SPRING edges stretched over 3x on Anny's mean female: conformed layer alone {int((stretch0 > 3).sum())}, "
          f"blend {int((stretch > 3).sum())} of {len(e)}")
    out = save_correspondence(corr, ROOT / "jaxbody" / "data" / "anny_to_spring.npz", meta=dict(
        derived_by="tools/derive_spring_correspondence.py",
        reference="the mean female mesh of the SPRING release of Zeng, Fu and Chao (MIT, (c) 2019 Yanhong Zeng)",
        unconformed_residual_mm=float(fit.residual_mm), smoothing=SMOOTHING))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
