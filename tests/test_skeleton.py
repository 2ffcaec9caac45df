"""The inverse fit's skeleton (jaxbody.inverse.skeleton): Anny's on Anny's topology, the part-labelled limbs
elsewhere; posing agrees with the rig's own skinning and with the rigid limb turns, and is undone exactly."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbody.inverse.skeleton import (
    ANNY_BONES,
    anny_skeleton,
    joints,
    limb_skeleton,
    posed,
    rotations,
    skeleton,
    unpose,
)


@pytest.fixture(scope="module")
def anny_body(mini_model):
    return jnp.asarray(np.asarray(mini_model.template), jnp.float32)


def _theta(n, scale=0.4, seed=0):
    return jnp.asarray(np.random.default_rng(seed).normal(size=(n, 3)) * scale, jnp.float32)


def test_anny_skeleton_poses_as_the_rig_skins(anny_body):
    """Agreement with the export's skinning (jaxbody.deformation.skinning over the shipped rig), written apart."""
    from jaxbody.data.rig import load_rig, regress_joints
    from jaxbody.deformation.skinning import skin

    sk, rig = anny_skeleton(), load_rig()
    theta = _theta(len(ANNY_BONES))
    local = rotations(sk, theta)
    assert [rig.labels[b] for b in sk.posed] == list(ANNY_BONES)
    still = np.ones(len(rig.labels), bool)
    still[list(sk.posed)] = False
    np.testing.assert_allclose(np.asarray(local)[still], np.broadcast_to(np.eye(3), (still.sum(), 3, 3)))
    want = skin(rig, anny_body, regress_joints(rig, anny_body), local)
    np.testing.assert_allclose(np.asarray(posed(sk, anny_body, theta)), np.asarray(want), atol=1e-6)
    np.testing.assert_allclose(np.asarray(posed(sk, anny_body, 0 * theta)), np.asarray(anny_body), atol=1e-6)


def test_a_bent_elbow_moves_the_forearm_only(anny_body):
    sk = anny_skeleton()
    theta = jnp.zeros((len(sk.names), 3)).at[sk.row("left elbow")].set(jnp.array([-0.5, 0.0, 0.0]))
    moved = np.linalg.norm(np.asarray(posed(sk, anny_body, theta) - anny_body), axis=1)
    forearm = np.asarray(sk.reach)[sk.row("left elbow")]
    assert moved[forearm > 0.99].min() > 1e-3  # the whole forearm and hand turn
    assert moved[forearm == 0].max() < 1e-6  # nothing it does not reach moves
    # the hand is farther from the elbow's axis than the forearm's start: it moves most
    hand = np.asarray(anny_body)[:, 0] > np.asarray(anny_body)[forearm > 0.99, 0].max() - 0.05
    assert moved[hand & (forearm > 0.99)].mean() > moved[forearm > 0.99].mean()


@pytest.mark.parametrize("kind", ["anny", "limbs"])
def test_unpose_undoes_a_pose_exactly(mini_model, anny_body, kind):
    m = mini_model
    sk = anny_skeleton() if kind == "anny" else limb_skeleton(m.arm_shares, m.shoulder_rings, m.leg_shares,
                                                                m.hip_rings)
    theta = _theta(len(sk.names), seed=1)
    out = posed(sk, anny_body, theta)
    assert np.abs(np.asarray(out - anny_body)).max() > 0.05  # turned, not a no-op
    back = unpose(sk, out, joints(sk, anny_body), theta)
    np.testing.assert_allclose(np.asarray(back), np.asarray(anny_body), atol=2e-5)


def test_limb_skeleton_is_the_rigid_limb_turn(mini_model, anny_body):
    """The part-labelled skeleton moves a body as jaxbody.deformation.articulation turns its limbs."""
    from jaxbody.deformation.articulation import articulate

    m = mini_model
    sk = limb_skeleton(m.arm_shares, m.shoulder_rings, m.leg_shares, m.hip_rings)
    theta = _theta(4, seed=2)
    shares = jnp.concatenate([m.arm_shares, m.leg_shares])
    rings = jnp.concatenate([m.shoulder_rings, m.hip_rings])
    np.testing.assert_allclose(np.asarray(posed(sk, anny_body, theta)),
                               np.asarray(articulate(anny_body, shares, rings, theta)), atol=2e-6)


def test_skeleton_picks_anny_on_its_topology_and_the_limbs_elsewhere(mini_model):
    assert skeleton(mini_model).names == tuple(ANNY_BONES.values())

    class Other:  # a model on another topology: the same arrays, its faces renumbered
        faces = np.random.default_rng(0).permutation(mini_model.n_vertices)[np.asarray(mini_model.faces)]
        arm_shares, shoulder_rings = mini_model.arm_shares, mini_model.shoulder_rings
        leg_shares, hip_rings = mini_model.leg_shares, mini_model.hip_rings

    other = skeleton(Other)
    assert other.names == ("left shoulder", "right shoulder", "left hip", "right hip")
    assert other.row("left hip") == 2
    with pytest.raises(ValueError, match="turns no 'left elbow'.*left shoulder"):
        other.row("left elbow")


def test_posing_is_jit_and_vmap_able(anny_body):
    sk = anny_skeleton()
    thetas = jnp.stack([_theta(8, seed=s) for s in range(3)])
    many = jax.jit(jax.vmap(posed, in_axes=(None, None, 0)))(sk, anny_body, thetas)
    np.testing.assert_allclose(np.asarray(many[2]), np.asarray(posed(sk, anny_body, thetas[2])), atol=1e-6)
