import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jaxbody.deformation.articulation import ARM_PARTS, TORSO_PART, arm_weights, articulate, rotation_matrix


@pytest.fixture(scope="module")
def spring_arms(spring_dir, spring_mean):
    from jaxbody.training.body_parts import spring_facet_parts

    v, f = spring_mean
    parts = spring_facet_parts(spring_dir / "body_part.obj", f)
    shares, rings = arm_weights(f, parts, len(v))
    return np.asarray(v, np.float32), np.asarray(f), parts, shares, rings


def test_rotation_matrix_matches_scipy():
    rng = np.random.default_rng(0)
    for w in [*rng.normal(size=(5, 3)), np.zeros(3), np.array([1e-8, 0, 0])]:
        np.testing.assert_allclose(np.asarray(rotation_matrix(jnp.asarray(w, jnp.float32))),
                                   Rotation.from_rotvec(w).as_matrix(), atol=1e-6)


def test_arm_weights_on_the_spring_topology(spring_arms):
    v, f, parts, shares, rings = spring_arms
    assert shares.shape == rings.shape == (2, len(v))
    assert shares.min() >= 0 and shares.max() <= 1
    np.testing.assert_allclose(rings.sum(1), 1.0, rtol=1e-5)
    for side, arm in enumerate(ARM_PARTS):
        hand = np.unique(f[parts == arm[2]])
        assert np.all(shares[side, hand] > 0.999)  # the hand is all arm
        torso_only = np.setdiff1d(np.unique(f[parts == TORSO_PART]), np.unique(f[np.isin(parts, arm)]))
        far = torso_only[np.linalg.norm(v[torso_only] - rings[side] @ v, axis=1) > 0.15]
        assert np.all(shares[side, far] < 1e-3)  # the body away from the shoulder is not
    centres = rings @ v
    # Two shoulders, a shoulder width apart, at shoulder height.
    assert 0.2 < np.linalg.norm(centres[0] - centres[1]) < 0.5
    height = v[:, 2].max() - v[:, 2].min()
    assert np.all((centres[:, 2] - v[:, 2].min()) / height > 0.7)


def test_articulate_is_rigid_on_the_arm_and_still_elsewhere(spring_arms):
    v, _, _, shares, rings = spring_arms
    theta = np.array([[0.1, -0.2, 0.3], [0.0, 0.25, -0.1]], np.float32)
    np.testing.assert_allclose(np.asarray(articulate(jnp.asarray(v), jnp.asarray(shares), jnp.asarray(rings),
                                                     jnp.zeros((2, 3)))), v, atol=1e-6)
    out = np.asarray(articulate(jnp.asarray(v), jnp.asarray(shares), jnp.asarray(rings), jnp.asarray(theta)))
    for side in range(2):
        c = rings[side] @ v
        arm = shares[side] == 1.0  # wholly on the arm
        expected = Rotation.from_rotvec(theta[side]).apply(v[arm] - c) + c  # an independent rotation
        np.testing.assert_allclose(out[arm], expected, atol=1e-5)
    still = (shares.max(0) < 1e-6)
    np.testing.assert_allclose(out[still], v[still], atol=1e-6)


def test_arm_weights_errors(spring_mean):
    v, f = spring_mean
    with pytest.raises(ValueError, match="one entry per face"):
        arm_weights(f, np.zeros(3, int), len(v))
    with pytest.raises(ValueError, match="lack arms"):
        arm_weights(f, np.zeros(len(f), int), len(v))
    parts = np.where(np.arange(len(f)) % 2 == 0, 4, 5)  # arms everywhere, no torso
    with pytest.raises(ValueError, match="do not meet the torso"):
        arm_weights(f, parts, len(v))


def test_unarticulate_undoes_a_turn_exactly_also_in_the_seam():
    from jaxbody.deformation.articulation import articulate_about, unarticulate

    rng = np.random.default_rng(0)
    v = jnp.asarray(rng.normal(size=(400, 3)), jnp.float32)
    shares = np.zeros((2, 400), np.float32)
    shares[0, :150] = rng.uniform(0, 1, 150)  # blended shares, as in the shoulder seam
    shares[1, 200:300] = 1.0
    centres = jnp.asarray(rng.normal(size=(2, 3)), jnp.float32)
    theta = jnp.asarray([[0.1, -0.4, 0.2], [0.0, 0.3, -0.1]], jnp.float32)
    turned = articulate_about(v, jnp.asarray(shares), centres, theta)
    back = unarticulate(turned, jnp.asarray(shares), centres, theta)
    np.testing.assert_allclose(back, v, atol=2e-6)
    # A plain turn by -theta does not undo the blended vertices (which is why it is solved).
    naive = articulate_about(turned, jnp.asarray(shares), centres, -theta)
    assert np.abs(np.asarray(naive) - np.asarray(v))[:150].max() > 1e-3
    np.testing.assert_allclose(unarticulate(v, jnp.asarray(shares), centres, 0 * theta), v, atol=1e-7)


def test_leg_weights_on_the_spring_topology(spring_arms):
    from jaxbody.deformation.articulation import HIP_PART, LEG_PARTS, leg_weights

    v, f, parts, arm_shares, _ = spring_arms
    shares, rings = leg_weights(f, parts, len(v))
    assert shares.shape == rings.shape == (2, len(v))
    np.testing.assert_allclose(rings.sum(1), 1.0, rtol=1e-5)
    for side, leg in enumerate(LEG_PARTS):
        foot = np.unique(f[parts == leg[2]])
        assert np.all(shares[side, foot] > 0.999)  # the foot is all leg
    # The limbs' shares add up to at most one anywhere (the crotch, where both legs meet, included):
    # the turns of arms and legs then add without one undoing another.
    assert np.all(np.concatenate([shares, arm_shares]).sum(0) <= 1.0 + 1e-6)
    centres = rings @ v
    height = v[:, 2].max() - v[:, 2].min()
    # Two hips about a hip width apart, at hip height (the top of the thigh: 40-55 % of the height).
    assert 0.1 < np.linalg.norm(centres[0] - centres[1]) < 0.3
    assert np.all(((centres[:, 2] - v[:, 2].min()) / height > 0.4) & ((centres[:, 2] - v[:, 2].min()) / height < 0.55))
    hip_only = np.setdiff1d(np.unique(f[parts == HIP_PART]), np.unique(f[np.isin(parts, LEG_PARTS)]))
    far = hip_only[np.linalg.norm(v[hip_only] - centres[0], axis=1) > 0.2]
    assert np.all(shares[0, far] < 1e-3)
    with pytest.raises(ValueError, match="lack legs"):
        leg_weights(f, np.zeros(len(f), int), len(v))
    with pytest.raises(ValueError, match="do not meet the hip part"):
        leg_weights(f, np.where(np.arange(len(f)) % 2 == 0, 10, 11), len(v))


def test_four_limbs_turn_and_turn_back(spring_arms):
    from jaxbody.deformation.articulation import leg_weights, unarticulate

    v, f, parts, arm_shares, arm_rings = spring_arms
    legs, hips = leg_weights(f, parts, len(v))
    shares, rings = jnp.asarray(np.concatenate([arm_shares, legs])), jnp.asarray(np.concatenate([arm_rings, hips]))
    theta = jnp.asarray([[0.1, -0.2, 0.3], [0.0, 0.25, -0.1], [0.0, 0.14, 0.2], [0.05, -0.14, -0.2]], jnp.float32)
    out = np.asarray(articulate(jnp.asarray(v), shares, rings, theta))
    c = np.asarray(rings) @ v
    for limb in range(4):
        whole = np.asarray(shares)[limb] == 1.0
        assert whole.sum() > 100
        expected = Rotation.from_rotvec(np.asarray(theta[limb])).apply(v[whole] - c[limb]) + c[limb]
        np.testing.assert_allclose(out[whole], expected, atol=1e-5)
    np.testing.assert_allclose(unarticulate(jnp.asarray(out), shares, jnp.asarray(c), theta), v, atol=2e-5)


def test_limb_shares_add_up_to_at_most_one_on_the_shipped_models():
    from jaxbody.deformation.articulation import check_limbs
    from jaxbody.model.file import load_model

    for sex in ("female", "male"):
        model = load_model(sex=sex)
        shares = np.concatenate([np.asarray(model.arm_shares), np.asarray(model.leg_shares)])
        check_limbs(shares)  # Anny's topology: the legs' blended shares meet at the crotch, adding up to one
        assert (np.minimum(shares[2], shares[3]) > 0).any()  # they do meet there
    with pytest.raises(ValueError, match="add up to 1.200 at vertex 3"):
        check_limbs(np.array([[0.0, 0.0, 0.5, 0.6], [0.0, 0.2, 0.5, 0.6]]))
