"""The named poses a body can be written in: ``a`` (the training A-pose), ``t``, ``relaxed`` and ``sitting``.

Each pose is set for *this* body from its own joints: a limb is turned so that
the line between two of its joints points where the pose wants it (the arm
from shoulder to wrist horizontal and straight out for ``t``; hanging
:data:`RELAXED_DEGREES` from the vertical, outward, for ``relaxed``; the thigh
forward and level and the shin straight down for ``sitting``, arms relaxed).
Forward is the way the feet point (toes ahead of the ankles), measured on the
body. The measurements of a body are always those of the standing training
pose; a pose only changes how the mesh is written.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from jaxbody.data.rig import Rig, regress_joints
from jaxbody.deformation.pose_names import POSES
from jaxbody.deformation.skinning import identity_pose, skin

__all__ = ["POSES", "RELAXED_DEGREES", "pose_rotations", "pose_parts", "posed"]

RELAXED_DEGREES = 6.0  # arms down: at least this far out from the vertical (more where the hips need it)
_DOWN = jnp.array([0.0, 0.0, -1.0])


def _turn(a: Float[Array, "3"], b: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """The smallest rotation taking direction ``a`` to direction ``b`` (Rodrigues; half a turn about an axis
    across ``a`` when they are opposite)."""
    a, b = a / jnp.linalg.norm(a), b / jnp.linalg.norm(b)
    axis = jnp.cross(a, b)
    s, c = jnp.linalg.norm(axis), jnp.dot(a, b)
    across = jnp.cross(a, jnp.where(jnp.abs(a[0]) < 0.9, jnp.array([1.0, 0.0, 0.0]), jnp.array([0.0, 1.0, 0.0])))
    k = jnp.where(s > 1e-6, axis / jnp.maximum(s, 1e-12), across / jnp.linalg.norm(across))
    kx = jnp.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return jnp.eye(3) + s * kx + (1.0 - c) * (kx @ kx)


def _arm_share(rig: Rig, side: str) -> Float[Array, " V"]:
    """Each vertex's skinning weight on the arm of ``side`` (the upper arm and every bone below it)."""
    arm = [rig.index(f"upperarm01.{side}")]
    for c, p in enumerate(rig.parents):
        if p in arm:
            arm.append(c)
    on_arm = jnp.isin(rig.skin_joints, jnp.asarray(arm))
    return jnp.sum(jnp.where(on_arm, rig.skin_weights, 0.0), axis=1)


def _hang(rig: Rig, v, j, side: str, out):
    """The smallest outward angle (radians) from the vertical, at least RELAXED_DEGREES, at which the hanging arm
    from the elbow down clears the torso beside it, by the forearm's thickness and 1 cm."""
    share = _arm_share(rig, side)
    shoulder, elbow, wrist = (j[rig.index(f"{b}.{side}")] for b in ("upperarm01", "lowerarm01", "wrist"))
    length = jnp.linalg.norm(wrist - shoulder)
    axis = (wrist - elbow) / jnp.linalg.norm(wrist - elbow)
    rel = v - elbow
    radial = jnp.linalg.norm(rel - (rel @ axis)[:, None] * axis, axis=1)
    forearm = (share > 0.9) & (rel @ axis > 0) & (rel @ axis < jnp.linalg.norm(wrist - elbow))
    thickness = jnp.nanpercentile(jnp.where(forearm, radial, jnp.nan), 90)
    angles = jnp.radians(jnp.arange(RELAXED_DEGREES, 46.0, 1.0))
    t = jnp.linspace(0.45, 1.0, 12)
    # Points of the hanging arm's line, (angle, t), and the torso's outward reach at each point's height.
    z = shoulder[2] - t[None] * length * jnp.cos(angles)[:, None]
    x = out * shoulder[0] + t[None] * length * jnp.sin(angles)[:, None]
    torso = (share < 0.5) & (out * v[:, 0] > 0)
    near = torso[None, None] & (jnp.abs(v[None, None, :, 2] - z[..., None]) < 0.015)
    reach = jnp.max(jnp.where(near, out * v[None, None, :, 0], -jnp.inf), axis=-1)
    clear = jnp.all(x >= reach + thickness + 0.01, axis=1)
    return jnp.where(jnp.any(clear), angles[jnp.argmax(clear)], angles[-1])


def _side(rig: Rig, v, j, side: str, forward):
    """The limb turns of one side, (bone, its rest direction, its target direction in world axes) of each pose."""
    at = lambda name: j[rig.index(f"{name}.{side}")]  # noqa: E731
    out = jnp.sign(at("upperarm01")[0] - j[rig.index("root")][0])  # +1 on the left (+x), -1 on the right
    arm = at("wrist") - at("upperarm01")
    hang = _hang(rig, v, j, side, out)
    down = jnp.array([out * jnp.sin(hang), 0.0, -jnp.cos(hang)])
    thigh = at("lowerleg01") - at("upperleg01")
    shin = at("foot") - at("lowerleg01")
    level = forward + thigh[0] * jnp.array([1.0, 0.0, 0.0])  # forward, keeping the knees as far apart
    # Seated, the hands rest on the thighs: the upper arm hangs, the forearm reaches forward and a little down.
    lap = forward * jnp.cos(jnp.radians(25.0)) + _DOWN * jnp.sin(jnp.radians(25.0))
    return {"t": [("upperarm01", arm, jnp.array([out, 0.0, 0.0]))],
            "relaxed": [("upperarm01", arm, down)],
            "sitting": [("upperarm01", at("lowerarm01") - at("upperarm01"), down),
                        ("lowerarm01", at("wrist") - at("lowerarm01"), lap),
                        ("upperleg01", thigh, level), ("lowerleg01", shin, _DOWN)]}


def pose_rotations(rig: Rig, vertices: Float[Array, "V 3"], joints: Float[Array, "J 3"], name: str
                   ) -> Float[Array, "J 3 3"]:
    """The local rotations (:mod:`jaxbody.deformation.skinning`) of pose ``name`` for a body with rest
    ``vertices`` and ``joints`` (metres, Z up). jit-able with ``name`` static."""
    if name not in POSES:
        raise ValueError(f"unknown pose {name!r}: use one of {', '.join(POSES)}")
    rotations = identity_pose(rig).astype(joints.dtype)
    if name == "a":
        return rotations
    toes = jnp.stack([joints[rig.index(f"toe3-1.{s}")] - joints[rig.index(f"foot.{s}")] for s in "LR"]).mean(0)
    forward = toes.at[2].set(0.0) / jnp.linalg.norm(toes[:2])
    parent = rig.parents
    for side in "LR":
        for bone, rest, target in _side(rig, vertices, joints, side, forward)[name]:
            c = rig.index(f"{bone}.{side}")
            g = jnp.eye(3, dtype=joints.dtype)  # the parent's world rotation: the turns set so far up its chain
            chain, p = [], parent[c]
            while p >= 0:
                chain.append(p)
                p = parent[p]
            for p in reversed(chain):
                g = g @ rotations[p]
            rotations = rotations.at[c].set(_turn(rest, g.T @ target).astype(joints.dtype))
    return rotations


@functools.partial(jax.jit, static_argnames="name")
def _parts(rig: Rig, v, name: str):
    joints = regress_joints(rig, v)
    rotations = pose_rotations(rig, v, joints, name)
    out = skin(rig, v, joints, rotations)
    lift = v[:, 2].min() - out[:, 2].min()
    return joints, rotations, out.at[:, 2].add(lift), lift


def pose_parts(rig: Rig, vertices: Float[Array, "V 3"], name: str
               ) -> tuple[Float[Array, "J 3"], Float[Array, "J 3 3"], Float[Array, "V 3"], Float[Array, ""]]:
    """The body's rest joints, the local rotations of pose ``name``, the posed vertices (metres, Z up), its
    lowest point kept at the height of the rest pose's (the floor for a jaxbody body), and the lift (metres)
    that put it there."""
    if name not in POSES:
        raise ValueError(f"unknown pose {name!r}: use one of {', '.join(POSES)}")
    if jnp.shape(vertices) != (rig.n_vertices, 3):
        raise ValueError(f"one body of Anny's topology, ({rig.n_vertices}, 3) vertices, is posed at a time; got "
                         f"{jnp.shape(vertices)} (jax.vmap this function for a batch)")
    return _parts(rig, jnp.asarray(vertices, jnp.float32), name)


def posed(rig: Rig, vertices: Float[Array, "V 3"], name: str) -> Float[Array, "V 3"]:
    """The body (metres, Z up, on Anny's topology) in pose ``name`` (:func:`pose_parts`); ``a`` returns the
    vertices unchanged."""
    if name == "a" and jnp.shape(vertices) == (rig.n_vertices, 3):
        return jnp.asarray(vertices, jnp.float32)
    return pose_parts(rig, vertices, name)[2]
