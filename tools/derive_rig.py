"""Derive the shipped rig, ``jaxbody/data/rig.npz``: Anny's skeleton, its skinning weights, and a joint regressor.

Anny (NAVER, Apache-2.0, CC0 assets) places its 104 bone heads by blend shapes
of its phenotype; a jaxbody body is a vertex array (Anny's closest body to a
real person plus a correction, or a map's output), so its joints are regressed
from its vertices: each joint an affine combination (weights summing to one,
so the joint moves with the body under any rigid or affine motion) of the K
vertices nearest to it on the training bodies' mean, fitted by ridge least
squares on Anny bodies drawn from jaxbody's population distribution (both
sexes). K and the ridge are chosen on a validation split whose surfaces carry
1 mm of noise (a regressor that only fits smooth Anny bodies amplifies a rough
surface's noise); the report gives the distance to Anny's own joints on a test
split no choice saw, smooth and noisy. The skinning
weights keep each vertex's 4 largest of Anny's (up to 9), renormalised: glTF
viewers (three.js, Unity) read one set of 4.

    python tools/derive_rig.py [--bodies 300]     # writes jaxbody/data/rig.npz and docs/rig.md
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
KS = (256, 512, 1024)  # candidate numbers of vertices a joint
RIDGES = (1e-7, 1e-6, 1e-5, 1e-4)  # candidate ridges, relative to the mean diagonal of a joint's normal matrix
NOISE = 0.001  # m: the surface noise (a scan fit's, a rough correction's) the choice must tolerate
INFLUENCES = 4


def _anny(pheno, local, **posing):
    import torch

    from jaxbody.data.synth import LOCAL_CHANGES, PHENOTYPES, anny_model

    model = anny_model()
    with torch.no_grad():
        return model(**posing, phenotype_kwargs={k: torch.as_tensor(pheno[:, i], dtype=model.dtype)
                                                 for i, k in enumerate(PHENOTYPES)},
                     local_changes_kwargs={k: torch.as_tensor(local[:, i], dtype=model.dtype)
                                           for i, k in enumerate(LOCAL_CHANGES)})


def anny_bodies(sex: str, n: int, seed: int):
    """(rest vertices (n, V, 3), rest bone heads (n, J, 3)) float64 metres of n Anny bodies of the population,
    and their parameters (phenotype, local changes)."""
    from jaxbody.data.synth import sample_parameters

    pheno, local = sample_parameters(sex, n, seed)
    out = _anny(pheno, local)
    return out["rest_vertices"].cpu().numpy(), out["rest_bone_heads"].cpu().numpy(), (pheno, local)


def anny_posed(params, rotations: np.ndarray) -> np.ndarray:
    """(n, V, 3) Anny's own skinning (its joints, all its weights) of its bodies ``params`` turned by our local
    ``rotations`` (n, J, 3, 3): our world rotations given as its 'world-orient' deltas (D = G R_rest)."""
    import torch

    from jaxbody.deformation.skinning import world_pose

    rest = _anny(*params)
    heads, frames = rest["rest_bone_heads"].cpu().numpy(), rest["rest_bone_poses"].cpu().numpy()
    g = np.asarray(world_pose(tuple(_parents()), heads, rotations.astype(np.float64))[0])
    delta = np.tile(np.eye(4), g.shape[:2] + (1, 1))
    delta[..., :3, :3] = g @ frames[..., :3, :3]
    delta[:, 0, :3, 3] = heads[:, 0]
    out = _anny(*params, pose_parameters=torch.as_tensor(delta), pose_parameterization="world-orient")
    return out["vertices"].cpu().numpy()


def _parents():
    from jaxbody.data.synth import anny_model

    return [int(p) for p in anny_model().bone_parents]


def nearest(template: np.ndarray, heads: np.ndarray, k: int) -> np.ndarray:
    """(J, k) indices of the k template vertices nearest each head."""
    d = np.linalg.norm(template[None] - heads[:, None], axis=-1)
    return np.argsort(d, axis=1)[:, :k]


def fit(vertices: np.ndarray, heads: np.ndarray, index: np.ndarray, ridge: float) -> np.ndarray:
    """(J, K) affine weights (rows sum to one) minimising the joints' squared error over bodies and axes, plus
    ``ridge`` (relative) times the squared distance of the weights from uniform; one KKT system a joint."""
    n_joints, k = index.shape
    a = vertices[:, index]  # (n, J, K, 3)
    a = a.transpose(1, 0, 3, 2).reshape(n_joints, -1, k)  # (J, n*3, K)
    y = heads.transpose(1, 0, 2).reshape(n_joints, -1)  # (J, n*3)
    gram = a.transpose(0, 2, 1) @ a
    lam = ridge * np.trace(gram, axis1=1, axis2=2) / k
    kkt = np.zeros((n_joints, k + 1, k + 1))
    kkt[:, :k, :k] = gram + lam[:, None, None] * np.eye(k)
    kkt[:, :k, k] = kkt[:, k, :k] = 1.0
    at_y = (a.transpose(0, 2, 1) @ y[..., None])[..., 0]
    rhs = np.concatenate([at_y + lam[:, None] / k, np.ones((n_joints, 1))], axis=1)
    return np.linalg.solve(kkt, rhs[..., None])[:, :k, 0]


def regressed(vertices: np.ndarray, index: np.ndarray, weights: np.ndarray) -> np.ndarray:
    return np.einsum("njkc,jk->njc", vertices[:, index], weights)


def errors(vertices, heads, index, weights) -> np.ndarray:
    """(n, J) distances in mm of the regressed joints from Anny's."""
    return 1000 * np.linalg.norm(regressed(vertices, index, weights) - heads, axis=-1)


def skin(model) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Each vertex's INFLUENCES largest bone weights, renormalised; the weight share dropped (mean, max)."""
    w = model.vertex_bone_weights.cpu().numpy().astype(np.float64)
    j = model.vertex_bone_indices.cpu().numpy().astype(np.int64)
    order = np.argsort(-w, axis=1)[:, :INFLUENCES]
    kept_w = np.take_along_axis(w, order, 1)
    kept_j = np.take_along_axis(j, order, 1)
    dropped = 1.0 - kept_w.sum(1) / w.sum(1)
    kept_j[kept_w == 0] = 0  # glTF: an unused influence has weight 0 (its joint index is then free; 0 by habit)
    return kept_j.astype(np.uint16), (kept_w / kept_w.sum(1, keepdims=True)).astype(np.float32), \
        float(dropped.mean()), float(dropped.max())


def main():
    from jaxbody.data.container import write_container
    from jaxbody.data.rig import FORMAT, FORMAT_VERSION, RIG
    from jaxbody.data.synth import anny_model

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bodies", type=int, default=600, help="Anny bodies a sex (60 % train, 20 % validation, "
                                                            "20 % test)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    parts = {}
    for s, sex in enumerate(("female", "male")):
        v, h, (pheno, local) = anny_bodies(sex, args.bodies, seed=9100 + s)
        a, b = int(0.6 * args.bodies), int(0.8 * args.bodies)
        parts[sex] = {"train": (v[:a], h[:a]), "validation": (v[a:b], h[a:b]), "test": (v[b:], h[b:]),
                      "test_parameters": (pheno[b:], local[b:])}
    split = {name: tuple(np.concatenate([parts[s][name][i] for s in parts]) for i in range(2))
             for name in ("train", "validation", "test")}
    tv, th = split["train"]
    template, mean_heads = tv.mean(0), th.mean(0)
    study = []
    vv, vh = split["validation"]
    noisy = vv + NOISE * np.random.default_rng(1).standard_normal(vv.shape)
    for k in KS:
        index = nearest(template, mean_heads, k)
        for ridge in RIDGES:
            w = fit(tv, th, index, ridge)
            e, en = errors(vv, vh, index, w), errors(noisy, vh, index, w)
            study.append((k, ridge, float(e.mean()), float(np.percentile(e, 99)), float(en.mean()),
                          float(np.percentile(en, 99)), float(en.max())))
    # The choice: lowest 99th percentile of the noisy validation error (a joint far off is what a rig shows).
    k, ridge = min(study, key=lambda r: r[5])[:2]
    index = nearest(template, mean_heads, k)
    weights = fit(tv, th, index, ridge)
    model = anny_model()
    skin_joints, skin_weights, dropped_mean, dropped_max = skin(model)
    labels = list(model.bone_labels)
    header = dict(derived_by="tools/derive_rig.py", joints=labels, parents=[int(p) for p in model.bone_parents],
                  vertices_per_joint=int(k), ridge=float(ridge), influences=INFLUENCES,
                  source="Anny's skeleton, skinning weights and bone heads (NAVER, Apache-2.0, CC0 assets), "
                         f"regressed on {len(tv)} of its bodies drawn from jaxbody's population distribution")
    write_container(ROOT / RIG, FORMAT, FORMAT_VERSION, header,
                    {"regressor_index": index.astype(np.int32), "regressor_weights": weights.astype(np.float32),
                     "skin_joints": skin_joints, "skin_weights": skin_weights}, compress=True)
    report(study, k, ridge, parts, index, weights, labels, dropped_mean, dropped_max, time.perf_counter() - t0)


def pose_rows(parts) -> list[str]:
    """Each named pose on the test bodies: our skinning (regressed joints, 4 weights) against Anny's own of the
    same turns, and the arm span against the A-pose's."""
    import jax
    import jax.numpy as jnp

    from jaxbody.data.rig import load_rig
    from jaxbody.deformation.named_poses import POSES, pose_parts

    load_rig.cache_clear()  # the file just written
    rig = load_rig()
    rows = []
    for sex, p in parts.items():
        v = jnp.asarray(p["test"][0], jnp.float32)
        span_a = np.ptp(p["test"][0][..., 0], axis=1)
        for name in POSES[1:]:
            _, rotations, ours, _ = (np.asarray(x) for x in jax.vmap(lambda b: pose_parts(rig, b, name))(v))
            theirs = anny_posed(p["test_parameters"], rotations)
            theirs[..., 2] += (p["test"][0][..., 2].min(1) - theirs[..., 2].min(1))[:, None]  # set down as ours
            d = 1000 * np.linalg.norm(ours - theirs, axis=-1)
            wider = 1000 * (np.ptp(ours[..., 0], axis=1) - span_a)
            rows.append(f"| {sex} | {name} | {np.median(d):.3f} | {np.percentile(d, 99):.2f} | {d.max():.1f} | "
                        f"{wider.min():+.0f} / {wider.mean():+.0f} |")
    return rows


def report(study, k, ridge, parts, index, weights, labels, dropped_mean, dropped_max, seconds):
    lines = ["# The rig: Anny's skeleton placed for a jaxbody body", "",
             "Written by `python tools/derive_rig.py`, which also writes `jaxbody/data/rig.npz` (a body's GLB carries "
             "this skeleton, `jaxbody.data.gltf`). A body's 104 joints (Anny's bone heads) are regressed from its "
             "vertices: each an affine combination of the vertices nearest it, fitted on Anny bodies drawn from "
             "jaxbody's population distribution; distances below are to Anny's own bone heads of bodies no fit or "
             "choice saw. These are Anny bodies, a best case: a calibrated body's correction moves the surface, "
             "and its joints with it, by a regression checked only on Anny's own.", "",
             "## Choice on the validation split (both sexes)", "",
             f"Each candidate's distances on the validation bodies as they are and with {1000 * NOISE:g} mm of noise "
             "on every vertex (seed 1).", "",
             "| vertices a joint | ridge | mean (mm) | 99th percentile (mm) | noisy: mean (mm) | noisy: 99th "
             "percentile (mm) | noisy: max (mm) |", "| --- | --- | --- | --- | --- | --- | --- |"]
    lines += [f"| {a} | {b:g} | {c:.2f} | {d:.2f} | {e:.2f} | {f:.2f} | {g:.2f} |" for a, b, c, d, e, f, g in study]
    lines += ["", f"Chosen (lowest noisy 99th percentile): {k} vertices a joint, ridge {ridge:g}.", "",
              "## Test split: regressed joints against Anny's", "",
              "| sex | surface | bodies | mean (mm) | 99th percentile (mm) | max (mm) | worst joint (its mean, mm) |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
    for sex, p in parts.items():
        v, h = p["test"]
        for what, surface in (("as Anny makes it", v),
                              (f"{1000 * NOISE:g} mm noise", v + NOISE * np.random.default_rng(2).standard_normal(
                                  v.shape))):
            e = errors(surface, h, index, weights)
            worst = int(np.argmax(e.mean(0)))
            lines.append(f"| {sex} | {what} | {len(e)} | {e.mean():.2f} | {np.percentile(e, 99):.2f} | "
                         f"{e.max():.2f} | {labels[worst]} ({e.mean(0)[worst]:.2f}) |")
    lines += ["", f"Skinning: each vertex keeps its {INFLUENCES} largest of Anny's weights, renormalised (glTF viewers "
              f"read one set of 4); the weight dropped is {100 * dropped_mean:.2f} % on average, "
              f"{100 * dropped_max:.1f} % at most. Derived in {seconds:.0f} s.", "",
              "## The named poses on the test bodies", "",
              "Each pose's turns (`jaxbody.deformation.named_poses`, set from the regressed joints) skinned two ways: "
              "ours (`jaxbody.deformation.skinning`: regressed joints, 4 weights a vertex, what the GLB holds) and "
              "Anny's own (its joints, all its weights, the same world rotations as its 'world-orient' deltas), "
              "both set down on the floor; distances over every vertex of every body. The arm span is the body's "
              "width along x, against the same body's in the A-pose (the goal for t: at least 100 mm wider).", "",
              "| sex | pose | median (mm) | 99th percentile (mm) | max (mm) | arm span vs A-pose, min / mean (mm) |",
              "| --- | --- | --- | --- | --- | --- |", *pose_rows(parts), ""]
    out = ROOT / "docs" / "rig.md"
    out.write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
