"""The spatial helpers of toro_envs.spatial against pinocchio and scipy."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from toro_envs.spatial import (
    compose_se2,
    matrix_to_se2,
    quat_to_mat,
    quat_wxyz,
    rot_z,
    rotvec_to_mat,
    se2_to_matrix,
)

RNG_SEED = 7


@pytest.fixture(scope="module")
def rotations() -> Rotation:
    """Random rotations, with the identity and half turns about each axis among them."""
    extra = Rotation.from_rotvec(np.pi * np.vstack([np.zeros(3), np.eye(3)]))
    return Rotation.concatenate([Rotation.random(200, random_state=RNG_SEED), extra])


def test_quat_wxyz_matches_scipy_and_pinocchio(rotations: Rotation) -> None:
    for rot, q_xyzw in zip(rotations.as_matrix(), rotations.as_quat(), strict=True):
        q = quat_wxyz(rot)
        assert q[0] >= 0.0 and abs(np.linalg.norm(q) - 1.0) < 1e-12
        expected = np.roll(q_xyzw, 1) * (1.0 if q_xyzw[3] >= 0 else -1.0)  # scipy is (x, y, z, w)
        # A half turn has w = 0, where q and -q both qualify: compare up to sign there.
        assert min(np.abs(q - expected).max(), np.abs(q + expected).max()) < 1e-12
        pq = pin.Quaternion(rot)  # pinocchio's coeffs() is (x, y, z, w) too
        np.testing.assert_allclose(pin.Quaternion(*q).toRotationMatrix(), pq.toRotationMatrix(), atol=1e-12)


def test_quat_to_mat_normalises_and_inverts_quat_wxyz(rotations: Rotation) -> None:
    for rot in rotations.as_matrix():
        np.testing.assert_allclose(quat_to_mat(quat_wxyz(rot)), rot, atol=1e-12)
    q = np.array([2.0, -1.0, 0.5, 3.0])  # not unit: the rotation of q / |q|
    expected = Rotation.from_quat(q, scalar_first=True).as_matrix()
    np.testing.assert_allclose(quat_to_mat(q), expected, atol=1e-12)
    with pytest.raises(ValueError, match="must not be zero"):
        quat_to_mat(np.zeros(4))


def test_rotvec_to_mat_matches_pinocchio_exp3() -> None:
    rng = np.random.default_rng(RNG_SEED)
    vectors = np.vstack([rng.normal(size=(100, 3)), np.zeros((1, 3)), [[1e-14, 0.0, 0.0]], [[0.0, np.pi, 0.0]]])
    for r in vectors:
        np.testing.assert_allclose(rotvec_to_mat(r), pin.exp3(r), atol=1e-12)
        np.testing.assert_allclose(rotvec_to_mat(r), Rotation.from_rotvec(r).as_matrix(), atol=1e-12)


def test_rot_z_matches_scipy() -> None:
    for theta in np.linspace(-4.0, 4.0, 17):
        np.testing.assert_allclose(rot_z(theta), Rotation.from_euler("z", theta).as_matrix(), atol=1e-15)


def test_se2_round_trip_and_frame() -> None:
    rng = np.random.default_rng(RNG_SEED)
    for x, y, yaw, z in rng.uniform(-3.0, 3.0, size=(50, 4)):
        t = se2_to_matrix(x, y, yaw, z=z)
        np.testing.assert_allclose(t[:3, :3], rot_z(yaw), atol=1e-15)
        np.testing.assert_allclose(t[:3, 3], (x, y, z))
        np.testing.assert_allclose(t[3], (0.0, 0.0, 0.0, 1.0))
        np.testing.assert_allclose(matrix_to_se2(t), (x, y, yaw), atol=1e-12)
    # yaw comes back in (-pi, pi]
    np.testing.assert_allclose(matrix_to_se2(se2_to_matrix(0.0, 0.0, 3 * np.pi / 2)), (0.0, 0.0, -np.pi / 2),
                               atol=1e-12)


def test_compose_se2_is_the_product_of_the_planar_poses() -> None:
    rng = np.random.default_rng(RNG_SEED)
    outer, poses = rng.uniform(-3.0, 3.0, size=3), rng.uniform(-3.0, 3.0, size=(20, 3))
    composed = compose_se2(outer, poses)
    for c, p in zip(composed, poses, strict=True):
        product = se2_to_matrix(*outer) @ se2_to_matrix(*p)
        np.testing.assert_allclose(se2_to_matrix(*c), product, atol=1e-12)  # yaw is not wrapped: compare poses
    assert np.array_equal(compose_se2(np.zeros(3), poses), poses)  # the identity keeps the poses bit for bit


def test_mat_to_rotvec_matches_scipy():
    """mat_to_rotvec inverts rotvec_to_mat for angles in [0, pi) and agrees with scipy."""
    from toro_envs.spatial import mat_to_rotvec

    rng = np.random.default_rng(4)
    for r in [np.zeros(3), *rng.uniform(-1.7, 1.7, size=(50, 3))]:
        m = rotvec_to_mat(r)
        np.testing.assert_allclose(mat_to_rotvec(m), Rotation.from_matrix(m).as_rotvec(), atol=1e-9)
