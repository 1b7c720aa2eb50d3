"""Small spatial helpers: quaternions, rotation matrices, rotation vectors and planar (SE(2)) poses.

The one home of these conversions for ``toro_envs`` and ``expert`` (DESIGN.md: poses are 4x4
homogeneous arrays; quaternions are MuJoCo's (w, x, y, z)). The rotation ones wrap MuJoCo's
``mju_*`` functions, so that they agree with the simulator bit for bit.

What is deliberately not here:
    * ``skew`` and ``log3``: ``toro_envs`` and ``expert`` use pinocchio's ``pin.skew`` and
      ``pin.log3``. ``controllers`` may not import ``toro_envs`` (DESIGN.md) and keeps its own
      for the 1 kHz loop: ``controllers/_kernels.py`` ``log3`` (compiled; compared with
      ``pin.log3`` in ``tests/test_controller.py``) and ``controllers/balancing.py`` ``skew``.
      ``reachability`` (same rule) keeps its vectorized rotations (``reachability/kinematics.py``,
      compared with pinocchio's forward kinematics in ``tests/test_reachability.py``).
    * The MuJoCo <-> pinocchio state conversion (quaternion order, free-joint velocity frame):
      :mod:`toro_envs.robot`.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

#: Norm below which a quaternion counts as zero (it names no rotation).
_QUAT_ZERO = 1e-9
#: Angle below which a rotation vector counts as the identity, [rad].
_ROTVEC_ZERO = 1e-12


def quat_wxyz(rot: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) -> quaternion (w, x, y, z), w >= 0."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot).flatten())
    return q if q[0] >= 0 else -q


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) -> rotation matrix (3, 3); the quaternion is normalised first.

    Raises:
        ValueError: a quaternion of norm below 1e-9 (it names no rotation).
    """
    q = np.asarray(q, dtype=float)
    norm = np.linalg.norm(q)
    if not norm > _QUAT_ZERO:
        raise ValueError("a target quaternion must not be zero")
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, q / norm)
    return out.reshape(3, 3)


def rotvec_to_mat(r: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) [rad] (axis times angle) -> matrix (3, 3)."""
    q = np.empty(4)
    angle = float(np.linalg.norm(r))
    mujoco.mju_axisAngle2Quat(q, r / angle if angle > _ROTVEC_ZERO else np.array([1.0, 0, 0]), angle)
    return quat_to_mat(q)


def mat_to_rotvec(rot: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) -> rotation vector (3,) [rad] (axis times angle, angle in [0, pi])."""
    quat, vec = np.empty(4), np.empty(3)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot, dtype=float).ravel())
    mujoco.mju_quat2Vel(vec, quat, 1.0)
    return vec


def rot_z(theta: float) -> np.ndarray:
    """Rotation (3, 3) by ``theta`` [rad] about z."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def neck_angles(torso_rot: np.ndarray, neck_pos: np.ndarray, point: np.ndarray, ranges: np.ndarray) -> np.ndarray:
    """The look-at law of the head: neck yaw and pitch (2,) [rad] that point the head at ``point`` (3,)
    [m] (world), from the torso's orientation (3, 3) and the neck's origin (3,) [m] in world (yaw
    about the torso's z, then pitch down), clipped to the joints' ``ranges`` (2, 2) [rad]. The one
    place of the law: :meth:`toro_envs.wbc.WholeBodyControl.look_at` commands it, and
    :meth:`toro_envs.readout.RobotReadout.camera_pose_looking_at` predicts where it puts the camera."""
    rel = torso_rot.T @ (point - neck_pos)
    yaw = np.arctan2(rel[1], rel[0])
    pitch = np.arctan2(-rel[2], np.hypot(rel[0], rel[1]))
    return np.clip([yaw, pitch], ranges[:, 0], ranges[:, 1])


def se2_to_matrix(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    """4x4 pose of a planar (x [m], y [m], yaw [rad]) at height z [m]."""
    c, s = math.cos(yaw), math.sin(yaw)
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    t[:3, 3] = (x, y, z)
    return t


def matrix_to_se2(t: np.ndarray) -> np.ndarray:
    """Planar part (x, y, yaw) of a 4x4 pose, (3,), [m, m, rad]."""
    return np.array([t[0, 3], t[1, 3], math.atan2(t[1, 0], t[0, 0])])


def compose_se2(outer: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Planar poses (M, 3) [m, m, rad] given in a frame at ``outer`` (x, y, yaw) -> in ``outer``'s parent frame.

    Written out rather than through 4x4 matrices so that an identity ``outer`` returns the poses
    bit for bit (the stored values stay exactly what the file says).
    """
    c, s = math.cos(outer[2]), math.sin(outer[2])
    x, y = poses[:, 0], poses[:, 1]
    return np.stack([outer[0] + c * x - s * y, outer[1] + s * x + c * y, outer[2] + poses[:, 2]], axis=1)


def pose_matrix(rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Pose (4, 4) from a rotation (3, 3, or MuJoCo's flat (9,) ``xmat`` rows) and a position (3,) [m]:
    the one place that turns MuJoCo's ``xmat`` / ``xpos`` pairs (bodies, sites, cameras) into poses."""
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = np.asarray(rot).reshape(3, 3), pos
    return pose
