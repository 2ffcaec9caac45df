"""The inverse fit's pose freedoms: a skeleton whose joints follow the body, and the bones the fit turns.

A scan rarely stands in the training pose: the arms hang higher or lower, an
elbow is bent, the feet stand apart. The fit poses the model body by linear
blend skinning (:func:`jaxbody.deformation.skinning.world_pose`: a bone turns
about its head after its parent's turn; a vertex moves by the blend of its
bones' rigid motions) on a :class:`Skeleton`:

- on Anny's topology (the default models), Anny's own skeleton and weights
  (:mod:`jaxbody.data.rig`: 104 bones, each head regressed from the vertices,
  4 weights a vertex), the fit turning the bones of :data:`ANNY_BONES` (each
  shoulder, elbow, hip and knee) and keeping every other at rest. Scans posed
  by Anny's skeleton are then in the fit's reach, and the body is measured
  back in the training pose the way Anny poses it;
- on any other topology (a model trained on SPRING meshes), the 16-part
  labelling's limbs (:mod:`jaxbody.deformation.articulation`): a root and four
  bones, each arm turned rigidly about its shoulder ring and each leg about its
  hip ring, the blended limb shares their weights (the same motion as
  :func:`~jaxbody.deformation.articulation.articulate`); no elbow or knee.

A pose is theta (L, 3): one rotation vector (radians, the model frame) a posed
bone. For a given theta, posing is linear in the body's vertices and joints
together, which the fit's closed-form Jacobian uses
(:mod:`jaxbody.inverse.residual`), and a posed body is turned back exactly,
vertex by vertex (:func:`unpose`). Every function is pure and jit/vmap-able;
:func:`skeleton` (on the host, once a fit) picks one for a model.
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from jaxtyping import Array, Float, Int

from jaxbody.data.faces import same_up_to_diagonals, topology_faces
from jaxbody.data.rig import load_rig
from jaxbody.deformation.articulation import rotation_matrix
from jaxbody.deformation.skinning import world_pose

__all__ = ["Skeleton", "skeleton", "anny_skeleton", "limb_skeleton", "joints", "rotations", "blend", "posed",
           "unpose", "joint_matrix", "ANNY_BONES", "LIMB_BONES"]

# Anny's bones the fit turns, and the name of each row of theta.
ANNY_BONES = {"upperarm01.L": "left shoulder", "upperarm01.R": "right shoulder",
              "lowerarm01.L": "left elbow", "lowerarm01.R": "right elbow",
              "upperleg01.L": "left hip", "upperleg01.R": "right hip",
              "lowerleg01.L": "left knee", "lowerleg01.R": "right knee"}
LIMB_BONES = ("left shoulder", "right shoulder", "left hip", "right hip")  # the limb skeleton's, in its order


class Skeleton(eqx.Module):
    """Bones (J), their heads regressed from the body, each vertex's weights (V, I), the bones the fit turns (L).

    parents: each bone's parent (-1 for the root; parents before children);
    posed: the bone of each row of theta; names: what each row turns ("left elbow", ...);
    head_index, head_weights: (J, K) vertices and weights of each bone's head (metres: the weighted sum);
    skin_index, skin_weights: (V, I) each vertex's bones and weights (rows sum to one);
    reach: (L, V) each posed bone's share of each vertex (the weight of the bone and of the bones below it).
    """

    parents: tuple[int, ...] = eqx.field(static=True)
    posed: tuple[int, ...] = eqx.field(static=True)
    names: tuple[str, ...] = eqx.field(static=True)
    head_index: Int[Array, "J K"]
    head_weights: Float[Array, "J K"]
    skin_index: Int[Array, "V I"]
    skin_weights: Float[Array, "V I"]
    reach: Float[Array, "L V"]

    def row(self, name: str) -> int:
        """The row of theta that turns ``name``; a ValueError naming the rows if there is none."""
        if name not in self.names:
            raise ValueError(f"this skeleton turns no {name!r}; it turns {', '.join(self.names)}")
        return self.names.index(name)


def _reach(parents, posed, skin_index, skin_weights, n_vertices) -> np.ndarray:
    below = np.zeros((len(posed), len(parents)), bool)
    for row, bone in enumerate(posed):
        below[row, bone] = True
        for c, p in enumerate(parents):  # parents before children: one pass finds every descendant
            if p >= 0 and below[row, p]:
                below[row, c] = True
    w = np.zeros((len(posed), n_vertices))
    for k in range(skin_index.shape[1]):
        w += below[:, skin_index[:, k]] * skin_weights[:, k]
    return w.astype(np.float32)


def anny_skeleton() -> Skeleton:
    """Anny's skeleton (the shipped rig), turning the bones of :data:`ANNY_BONES`."""
    rig = load_rig()
    posed = tuple(rig.index(b) for b in ANNY_BONES)
    idx, w = np.asarray(rig.skin_joints), np.asarray(rig.skin_weights)
    return Skeleton(parents=rig.parents, posed=posed, names=tuple(ANNY_BONES.values()),
                    head_index=rig.regressor_index, head_weights=rig.regressor_weights,
                    skin_index=jnp.asarray(idx, jnp.int32), skin_weights=jnp.asarray(w, jnp.float32),
                    reach=jnp.asarray(_reach(rig.parents, posed, idx, w, rig.n_vertices)))


def limb_skeleton(arm_shares, shoulder_rings, leg_shares, hip_rings) -> Skeleton:
    """The part-labelled limbs as a skeleton: a root (every vertex's remaining weight, head at the origin) and
    one bone a limb (its blended share; head the centre of its joint ring), each turned by the fit."""
    shares = np.concatenate([np.asarray(arm_shares), np.asarray(leg_shares)]).astype(np.float64)
    rings = np.concatenate([np.asarray(shoulder_rings), np.asarray(hip_rings)]).astype(np.float64)
    n_limbs, n_vertices = shares.shape
    weights = np.concatenate([np.clip(1.0 - shares.sum(0), 0.0, 1.0)[None], shares]).T  # (V, 1 + L)
    k = max(int((rings > 0).sum(1).max()), 1)
    head_index = np.zeros((1 + n_limbs, k), np.int32)
    head_weights = np.zeros((1 + n_limbs, k), np.float32)  # the root's head: the origin (its turn is none)
    for limb in range(n_limbs):
        on = np.flatnonzero(rings[limb] > 0)
        head_index[1 + limb, :len(on)], head_weights[1 + limb, :len(on)] = on, rings[limb, on]
    return Skeleton(parents=(-1,) + (0,) * n_limbs, posed=tuple(range(1, 1 + n_limbs)), names=LIMB_BONES,
                    head_index=jnp.asarray(head_index), head_weights=jnp.asarray(head_weights),
                    skin_index=jnp.asarray(np.broadcast_to(np.arange(1 + n_limbs, dtype=np.int32),
                                                           (n_vertices, 1 + n_limbs)).copy()),
                    skin_weights=jnp.asarray(weights, jnp.float32), reach=jnp.asarray(shares, jnp.float32))


def skeleton(model) -> Skeleton:
    """The skeleton the fit poses ``model``'s body with: Anny's on Anny's topology, else the part-labelled limbs."""
    faces = np.ascontiguousarray(np.asarray(model.faces))
    if _on_anny(faces.tobytes(), faces.dtype.str, faces.shape):
        return anny_skeleton()
    return limb_skeleton(model.arm_shares, model.shoulder_rings, model.leg_shares, model.hip_rings)


@functools.lru_cache(maxsize=8)
def _on_anny(faces: bytes, dtype: str, shape: tuple[int, ...]) -> bool:
    """Are these faces Anny's (up to quad diagonals)? Kept per faces: reading and comparing the shipped topology
    is a tenth of a second, and every fit of a model asks of the same faces."""
    anny = topology_faces("anny")
    return anny is not None and same_up_to_diagonals(np.frombuffer(faces, dtype).reshape(shape), anny)


def joint_matrix(sk: Skeleton, n_vertices: int) -> sp.csr_matrix:
    """(J, V) sparse: its product with a body's (V, 3) vertices is the body's bone heads (on the host)."""
    j, k = np.asarray(sk.head_index).shape
    return sp.csr_matrix((np.asarray(sk.head_weights, np.float64).ravel(),
                          (np.repeat(np.arange(j), k), np.asarray(sk.head_index).ravel())), shape=(j, n_vertices))


def joints(sk: Skeleton, vertices: Float[Array, "V 3"]) -> Float[Array, "J 3"]:
    """The bone heads (metres) of a body."""
    return jnp.einsum("jkc,jk->jc", vertices[sk.head_index], sk.head_weights.astype(vertices.dtype))


def rotations(sk: Skeleton, theta: Float[Array, "L 3"]) -> Float[Array, "J 3 3"]:
    """Each bone's local rotation: the posed bones' from theta (rotation vectors, radians), the rest none."""
    eye = jnp.broadcast_to(jnp.eye(3, dtype=theta.dtype), (len(sk.parents), 3, 3))
    return eye.at[jnp.asarray(sk.posed)].set(jax.vmap(rotation_matrix)(theta))


def blend(sk: Skeleton, skin_index: Int[Array, "P I"], skin_weights: Float[Array, "P I"],
          vertices: Float[Array, "P 3"], heads: Float[Array, "J 3"], theta: Float[Array, "L 3"]
          ) -> Float[Array, "P 3"]:
    """Vertices (any subset of a body's, with their rows of the skin tables) posed by theta about ``heads``.

    Linear in (vertices, heads) together for a given theta: what the fit's closed-form Jacobian relies on.
    """
    g, posed_heads = world_pose(sk.parents, heads, rotations(sk, theta))
    local = vertices[:, None, :] - heads[skin_index]  # (P, I, 3)
    moved = jnp.einsum("pkij,pkj->pki", g[skin_index], local) + posed_heads[skin_index]
    return jnp.einsum("pk,pki->pi", skin_weights.astype(vertices.dtype), moved)


def posed(sk: Skeleton, vertices: Float[Array, "V 3"], theta: Float[Array, "L 3"]) -> Float[Array, "V 3"]:
    """The body posed by theta, its joints regressed from itself."""
    return blend(sk, sk.skin_index, sk.skin_weights, vertices, joints(sk, vertices), theta)


def unpose(sk: Skeleton, vertices: Float[Array, "V 3"], heads: Float[Array, "J 3"], theta: Float[Array, "L 3"]
           ) -> Float[Array, "V 3"]:
    """The inverse of :func:`blend` on a whole body: its vertices turned back to the rest pose.

    Posing maps each vertex affinely, v -> M v + c with M = sum_k w_k G_k and c =
    sum_k w_k (H_k - G_k h_k) over its bones, so each is solved back exactly
    (also in a blended seam, where turning by -theta would not undo it).
    ``heads``: the rest pose's (the unposed body's) joints.
    """
    g, posed_heads = world_pose(sk.parents, heads, rotations(sk, theta))
    w = sk.skin_weights.astype(vertices.dtype)
    gi = g[sk.skin_index]  # (V, I, 3, 3)
    m = jnp.einsum("vk,vkij->vij", w, gi)
    c = jnp.einsum("vk,vki->vi", w, posed_heads[sk.skin_index] - jnp.einsum("vkij,vkj->vki", gi,
                                                                            heads[sk.skin_index]))
    return jnp.linalg.solve(m, (vertices - c)[..., None])[..., 0]
