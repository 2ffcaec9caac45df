"""Bodies in other poses than the training A-pose, posed by Anny's own skeleton, for the inverse mode's evaluation.

The models are trained on Anny bodies in its rest pose; a person in a scanner
holds their arms higher or lower, bends an elbow, stands with the feet apart.
Each pose of :data:`POSES` turns bones of Anny's skeleton (a delta rotation
about a world axis at the bone's head: 0 x, 1 y, 2 z, degrees) and skins the
body with Anny's weights. The fit poses the model body with Anny's skeleton too
(:mod:`jaxbody.inverse.skeleton`: each shoulder, elbow, hip and knee), but
through the shipped rig (regressed joints, 4 weights a vertex), not Anny's own
code; :func:`rig_posed` poses any body on Anny's topology that way.
"""

from __future__ import annotations

import numpy as np

__all__ = ["POSES", "posed_bodies", "rig_posed"]

# Left side first; the left arm and leg lie at +x, the front at -y. Signs chosen on a rendered body: a
# negative turn about y raises the left arm outward, a negative turn about x bends the elbow forward (the
# forearm toward -y), a positive one the knee backward.
POSES: dict[str, dict[str, tuple[int, float]]] = {
    "arms raised 20 deg": {"upperarm01.L": (1, -20.0), "upperarm01.R": (1, 20.0)},
    "arms lowered 15 deg": {"upperarm01.L": (1, 15.0), "upperarm01.R": (1, -15.0)},
    "elbows bent 30 deg": {"lowerarm01.L": (0, -30.0), "lowerarm01.R": (0, -30.0)},
    "legs apart 8 deg": {"upperleg01.L": (1, -8.0), "upperleg01.R": (1, 8.0)},
    "knees bent 15 deg": {"lowerleg01.L": (0, 15.0), "lowerleg01.R": (0, 15.0)},
}


def _turn(axis: int, degrees: float, n: int):
    import torch

    a = np.radians(degrees)
    x, y, z = np.eye(3)[axis]
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    t = np.eye(4)
    t[:3, :3] = np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * (k @ k)
    return torch.as_tensor(np.repeat(t[None], n, axis=0))


def posed_bodies(parameters: np.ndarray, pose: str | None) -> np.ndarray:
    """(n, V, 3) float64 metres: the Anny bodies of ``parameters`` (n, P), phenotype then local changes
    (a dataset's ``parameters``), in ``pose`` (None: Anny's rest pose), standing on the floor as the datasets'
    bodies do.

    These are Anny's own bodies: a calibrated dataset's bodies also carry the real-people correction
    (:mod:`jaxbody.training.correction`, a displacement of the rest pose), which is not posed here, so the truth
    for a posed body is the same parameters' body in the rest pose, not the dataset's vertices.
    """
    import torch

    from jaxbody.data.mesh_graph import place_on_floor
    from jaxbody.data.synth import LOCAL_CHANGES, PHENOTYPES, anny_model

    if pose is not None and pose not in POSES:
        raise ValueError(f"unknown pose {pose!r}; choose one of {', '.join(POSES)}")
    p = np.asarray(parameters, np.float64)
    if p.ndim != 2 or p.shape[1] != len(PHENOTYPES) + len(LOCAL_CHANGES):
        raise ValueError(f"parameters must be (n, {len(PHENOTYPES) + len(LOCAL_CHANGES)}), got {p.shape}")
    model = anny_model()
    with torch.no_grad():
        # Anny takes no empty pose: the rest pose is asked for by giving none.
        posing = {} if pose is None else {"pose_parameters": {bone: _turn(axis, deg, len(p)).to(model.dtype)
                                                              for bone, (axis, deg) in POSES[pose].items()}}
        out = model(
            **posing,
            phenotype_kwargs={k: torch.as_tensor(p[:, i], dtype=model.dtype) for i, k in enumerate(PHENOTYPES)},
            local_changes_kwargs={k: torch.as_tensor(p[:, len(PHENOTYPES) + i], dtype=model.dtype)
                                  for i, k in enumerate(LOCAL_CHANGES)},
        )
    return np.asarray(place_on_floor(out["vertices"].cpu().numpy()), np.float64)


def rig_posed(vertices: np.ndarray, pose: str) -> np.ndarray:
    """(n, V, 3) float64 metres: bodies (n, V, 3) on Anny's topology (a dataset's, real-people correction and
    all) in ``pose``, skinned through the shipped rig (:mod:`jaxbody.deformation.skinning`: joints regressed
    from each body, Anny's 4 largest weights a vertex) and set on the floor. The fit poses with the same rig, so
    these test its pose freedom on bodies of its own population, a best case; :func:`posed_bodies` is Anny's
    own posing of Anny's own bodies."""
    import jax
    import jax.numpy as jnp

    from jaxbody.data.mesh_graph import place_on_floor
    from jaxbody.data.rig import load_rig, regress_joints
    from jaxbody.deformation.articulation import rotation_matrix
    from jaxbody.deformation.skinning import identity_pose, skin

    if pose not in POSES:
        raise ValueError(f"unknown pose {pose!r}; choose one of {', '.join(POSES)}")
    rig = load_rig()
    local = identity_pose(rig)
    for bone, (axis, degrees) in POSES[pose].items():
        local = local.at[rig.index(bone)].set(rotation_matrix(jnp.asarray(np.eye(3)[axis] * np.radians(degrees),
                                                                             jnp.float32)))
    v = jnp.asarray(vertices, jnp.float32)
    out = jax.vmap(lambda u: skin(rig, u, regress_joints(rig, u), local))(v)
    return np.asarray(place_on_floor(np.asarray(out, np.float64)), np.float64)
