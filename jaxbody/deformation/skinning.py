"""Forward kinematics and linear blend skinning on a rig with world-aligned rest frames.

A pose is one local rotation a bone, ``(J, 3, 3)``, in the rest pose's world
axes: bone c turns by ``r_c`` about its head, after its parent's turn, so its
world rotation is ``G_c = G_parent r_c`` and its head goes to
``G_parent (h_c - h_parent) + posed head of the parent``. A vertex moves by the
blend of its bones' rigid motions ``x -> G_c (x - h_c) + posed h_c``. This is
what a glTF joint hierarchy with rest translations ``h_c - h_parent`` and node
rotations ``r_c`` gives (:mod:`jaxbody.data.gltf`); every function is pure and
jit/vmap-able, the chain one batched product per depth of the tree.
"""

from __future__ import annotations

import functools

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxbody.data.rig import Rig

__all__ = ["world_pose", "skin", "identity_pose"]


@functools.lru_cache(maxsize=8)
def _levels(parents: tuple[int, ...]) -> tuple[np.ndarray, ...]:
    """The bones grouped by depth in the tree (the root alone first)."""
    depth = np.zeros(len(parents), np.int64)
    for c, p in enumerate(parents[1:], 1):
        depth[c] = depth[p] + 1
    return tuple(np.flatnonzero(depth == d) for d in range(depth.max() + 1))


def identity_pose(rig: Rig) -> Float[Array, "J 3 3"]:
    """The rest pose: no bone turned."""
    return jnp.broadcast_to(jnp.eye(3, dtype=jnp.float32), (len(rig.labels), 3, 3))


def world_pose(parents: tuple[int, ...], joints: Float[Array, "*B J 3"], rotations: Float[Array, "*B J 3 3"]
               ) -> tuple[Float[Array, "*B J 3 3"], Float[Array, "*B J 3"]]:
    """Each bone's world rotation ``G`` and posed head, from the rest heads ``joints`` (metres) and the local
    ``rotations`` of a pose."""
    joints, rotations = jnp.asarray(joints), jnp.asarray(rotations)
    parent = np.asarray(parents)
    levels = _levels(tuple(parents))
    root = levels[0]
    g = jnp.zeros(rotations.shape, rotations.dtype).at[..., root, :, :].set(rotations[..., root, :, :])
    heads = jnp.zeros(joints.shape, joints.dtype).at[..., root, :].set(joints[..., root, :])
    for level in levels[1:]:
        p = parent[level]
        gp = g[..., p, :, :]
        g = g.at[..., level, :, :].set(gp @ rotations[..., level, :, :])
        offset = joints[..., level, :] - joints[..., p, :]
        heads = heads.at[..., level, :].set(heads[..., p, :] + jnp.einsum("...ij,...j->...i", gp, offset))
    return g, heads


def skin(rig: Rig, vertices: Float[Array, "*B V 3"], joints: Float[Array, "*B J 3"],
         rotations: Float[Array, "*B J 3 3"]) -> Float[Array, "*B V 3"]:
    """The body's vertices (metres) in the pose ``rotations``, by linear blend skinning with the rig's 4 weights."""
    g, heads = world_pose(rig.parents, joints, rotations)
    idx, w = rig.skin_joints, rig.skin_weights.astype(vertices.dtype)
    gv = g[..., idx, :, :]  # (*B, V, 4, 3, 3)
    local = vertices[..., None, :] - joints[..., idx, :]  # (*B, V, 4, 3)
    moved = jnp.einsum("...kij,...kj->...ki", gv, local) + heads[..., idx, :]
    return jnp.einsum("...k,...ki->...i", w, moved)
