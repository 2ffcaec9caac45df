"""Anny's skeleton for a body on Anny's topology: its joints regressed from the vertices, its skinning weights.

The shipped ``rig.npz`` (``tools/derive_rig.py``, from Anny: NAVER,
Apache-2.0, CC0 assets) holds Anny's 104 bones (names and parents), each
vertex's 4 largest skinning weights, and a joint regressor: each joint (a bone
head) an affine combination of the vertices nearest it, so the joints of any
body on Anny's topology, a calibrated one or a map's output, follow its
surface (``docs/rig.md``: on Anny bodies no fit saw, half a millimetre from
Anny's own on average, 3 mm at the 99th percentile, the neck's top joint
the worst at 5 mm on average). The rest frames are world-aligned: a bone's rest pose is
its head, with no rotation, which is all linear blend skinning needs and what
a glTF joint node holds.
"""

from __future__ import annotations

import functools
from importlib import resources
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from jaxbody.data.container import read_container

__all__ = ["Rig", "load_rig", "regress_joints", "RIG", "FORMAT", "FORMAT_VERSION"]

FORMAT, FORMAT_VERSION = "jaxbody.Rig", 1
RIG = "jaxbody/data/rig.npz"


class Rig(eqx.Module):
    """Anny's skeleton and skinning for its topology (V = 13718 vertices, J = 104 joints, 4 influences).

    labels: the J bone names (Anny's: ``upperarm01.L``, ...; ``.L`` is the body's left, +x);
    parents: each bone's parent index (-1 for the root), parents before children;
    regressor_index, regressor_weights: (J, K) vertices and affine weights (rows sum to one) of each joint;
    skin_joints, skin_weights: (V, 4) each vertex's bones and weights (rows sum to one).
    """

    labels: tuple[str, ...] = eqx.field(static=True)
    parents: tuple[int, ...] = eqx.field(static=True)
    regressor_index: Int[Array, "J K"]
    regressor_weights: Float[Array, "J K"]
    skin_joints: Int[Array, "V 4"]
    skin_weights: Float[Array, "V 4"]

    @property
    def n_vertices(self) -> int:
        return int(self.skin_joints.shape[0])

    def index(self, label: str) -> int:
        """The index of bone ``label``; a ValueError naming the bones if there is none."""
        if label not in self.labels:
            raise ValueError(f"the rig has no bone {label!r}; its bones: {', '.join(self.labels)}")
        return self.labels.index(label)


@functools.lru_cache(maxsize=1)
def load_rig() -> Rig:
    """The shipped rig (read once a process)."""
    path = Path(str(resources.files("jaxbody.data") / "rig.npz"))
    header, a = read_container(path, FORMAT, FORMAT_VERSION, remedy="reinstall jaxbody (or rerun "
                               "tools/derive_rig.py)", required=("regressor_index", "regressor_weights",
                                                                 "skin_joints", "skin_weights"))
    parents = tuple(int(p) for p in header["parents"])
    if parents[0] != -1 or any(not 0 <= p < i for i, p in enumerate(parents) if i):
        raise ValueError(f"{path}: the bones' parents must come before them, the root first")
    return Rig(labels=tuple(header["joints"]), parents=parents,
               regressor_index=jnp.asarray(a["regressor_index"], jnp.int32),
               regressor_weights=jnp.asarray(a["regressor_weights"], jnp.float32),
               skin_joints=jnp.asarray(a["skin_joints"].astype(np.int32)),
               skin_weights=jnp.asarray(a["skin_weights"], jnp.float32))


def regress_joints(rig: Rig, vertices: Float[Array, "*B V 3"]) -> Float[Array, "*B J 3"]:
    """The body's J joints (bone heads), metres, in the vertices' frame; jit- and vmap-able.

    Raises ValueError (at trace time) when the vertices are not on Anny's topology.
    """
    if vertices.shape[-2:] != (rig.n_vertices, 3):
        raise ValueError(f"the rig is Anny's: a body of ({rig.n_vertices}, 3) vertices, got "
                         f"{tuple(vertices.shape[-2:])}; a body on another topology has no skeleton here")
    v = jnp.asarray(vertices)
    return jnp.einsum("...jkc,jk->...jc", v[..., rig.regressor_index, :], rig.regressor_weights.astype(v.dtype))
