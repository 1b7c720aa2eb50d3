"""The walk's compiled per-tick arithmetic (toro_envs.locomotion._walk_frame_into) against its reference
forms (Walk._plan_yaw, Walk._hand_frame, toro_envs.spatial.rot_z): pure numbers, no simulator."""

from __future__ import annotations

import numpy as np

from controllers import WalkSample
from controllers.swing import pose_matrix
from toro_envs.locomotion import Walk, _walk_frame_into
from toro_envs.spatial import rot_z


def test_compiled_walk_frame_equals_the_reference() -> None:
    """Random sole poses (yaws across +-pi), twists, start orientation and hand offsets: the pelvis
    orientation, yaw rate and hand targets within 1e-12 of the numpy forms."""
    rng = np.random.default_rng(0)
    walk = Walk()
    for _ in range(200):
        s = WalkSample()
        for f in range(2):
            pose_matrix(*rng.uniform(-3, 3, 2), 0.01, rng.uniform(-np.pi, np.pi), s.foot_poses[f])
        s.foot_twists[:] = rng.normal(size=(2, 6))
        s.com[:] = rng.uniform(-3, 3, 3)
        walk._sample = s
        yaw0 = rng.uniform(-np.pi, np.pi)
        rot0 = rot_z(rng.uniform(-np.pi, np.pi)) @ np.linalg.qr(rng.normal(size=(3, 3)))[0]
        rel = np.stack([np.linalg.inv(walk._hand_frame()) @ pose_matrix(*rng.normal(size=3), 1.0, np.eye(4))
                        for _ in range(2)])
        rel[:, :3, :3] = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        rot, omega, hands = np.empty((3, 3)), np.zeros(3), np.empty((2, 4, 4))
        _walk_frame_into(s.foot_poses, s.foot_twists, s.com, yaw0, rot0, rel, rot, omega, hands)
        yaw = walk._plan_yaw(s)
        np.testing.assert_allclose(rot, rot_z(yaw - yaw0) @ rot0, rtol=0, atol=1e-12)
        assert abs(omega[2] - 0.5 * (s.foot_twists[0, 5] + s.foot_twists[1, 5])) <= 1e-15 and not omega[:2].any()
        for j in range(2):
            np.testing.assert_allclose(hands[j], walk._hand_frame() @ rel[j], rtol=0, atol=1e-12)
