"""What the robot knows of itself: a documented, read-only view of one compiled scene.

A :class:`RobotReadout` is created by the env once per compiled scene (at every reset) and exposed
as ``env.unwrapped.readout``. Every id and address is looked up once, in the constructor; each
method reads the current simulation state and returns copies, so nothing a caller does with a
result changes the simulation.

What it gives is what a real TORO measures or commands itself: joint angles (encoders), the
pelvis pose (the simulator's, standing in for the state estimate the controller runs on), its own
drifting estimate of that pose from leg odometry and the IMU (:meth:`RobotReadout.odometry_pose`),
the poses that follow from them by forward kinematics (the TCP, the head camera, the collision
spheres of its own body, the sole corners), the finger closure, and the controller targets it is
following. It never gives an object's state: the configuration it reports has every non-robot
body at the model's default, and the planning model names the object bodies that a collision checker must ignore.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from controllers import Targets
from toro_envs import constants as C
from toro_envs.spatial import matrix_to_se2, neck_angles, pose_matrix

#: Corner sites of each sole (front/back, left/right), in this order per foot.
SOLE_CORNERS = ("fl", "fr", "bl", "br")
#: Sole corner sites of both feet; their convex hull in the floor plane is the support polygon.
SOLE_CORNER_SITES = tuple(f"{s}_sole_{c}" for s in C.SIDES for c in SOLE_CORNERS)


@dataclass(frozen=True)
class Setpoints:
    """A copy of the controller targets being followed.

    Attributes:
        com: CoM target in world, (3,) [m].
        base_rot: CoM-frame (pelvis) orientation target in world, (3, 3).
        hands: TCP pose targets in world, one (4, 4) per controlled hand (the right hand first).
    """

    com: np.ndarray
    base_rot: np.ndarray
    hands: tuple[np.ndarray, ...]


@dataclass(frozen=True)
class PlanningModel:
    """The scene model a motion planner's collision checker uses.

    Attributes:
        model: the compiled scene (robot, floor, tables and objects); the same object for the
            whole scene, so that a planner can build its structures once per scene.
        ignore_bodies: names of the bodies a robot does not know from its model (the objects):
            a checker ignores their geoms and takes objects from perception instead.
    """

    model: mujoco.MjModel
    ignore_bodies: tuple[str, ...]


class RobotReadout:
    """Read-only readout of the robot in one compiled scene.

    Args:
        model: the compiled scene model (contains TORO).
        data: its simulation data (read, never written).
        targets: returns the controller targets in force (read at each :meth:`setpoints` call).
        object_prefix: bodies whose names start with it are objects (not known to the robot).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, targets: Callable[[], Targets],
                 object_prefix: str = "object", odometry: Callable[[], np.ndarray] | None = None) -> None:
        m = model
        self._model, self._data, self._targets, self._odometry = m, data, targets, odometry
        self._pelvis = m.body(C.BASE_BODY).id
        self._tcp = m.site(C.CHAIN_TIP).id
        self._camera = m.camera(C.HEAD_CAMERA).id
        self._torso, self._neck = m.body(C.TORSO_BODY).id, m.body(C.NECK_BODY).id
        neck_joints = [m.joint(j).id for j in C.NECK_JOINTS]
        self._neck_qpos, self._neck_range = m.jnt_qposadr[neck_joints].copy(), m.jnt_range[neck_joints].copy()
        self._scratch: mujoco.MjData | None = None  # for camera_pose_looking_at (made on first use)
        self._corners = np.array([m.site(s).id for s in SOLE_CORNER_SITES])
        self._joint_qpos = {m.joint(j).name: int(m.jnt_qposadr[j]) for j in range(m.njnt) if m.joint(j).name}
        self._fingers = np.array([self._joint_qpos[f"r_{f}_flex"] for f in C.FINGERS[1:]])
        self._finger_closed = np.array([m.jnt_range[m.joint(f"r_{f}_flex").id, 1] for f in C.FINGERS[1:]])
        robot = m.body_rootid[m.geom_bodyid] == self._pelvis
        self._self_geoms = np.flatnonzero(robot & (m.geom_contype != 0))
        objects = [m.body(b).name for b in range(m.nbody) if m.body(b).name.startswith(object_prefix)]
        self._robot_qpos = self._robot_qpos_mask(m, objects)
        self._planning = PlanningModel(m, tuple(objects))

    @staticmethod
    def _robot_qpos_mask(m: mujoco.MjModel, objects: Sequence[str]) -> np.ndarray:
        """(nq,) True where qpos belongs to a joint that is not an object's."""
        mask = np.ones(m.nq, dtype=bool)
        for name in objects:
            body = m.body(name)
            for j in range(int(body.jntadr[0]), int(body.jntadr[0] + body.jntnum[0])):
                start = int(m.jnt_qposadr[j])
                kind = m.jnt_type[j]
                width = 7 if kind == mujoco.mjtJoint.mjJNT_FREE else 4 if kind == mujoco.mjtJoint.mjJNT_BALL else 1
                mask[start : start + width] = False
        return mask

    def pelvis_pose(self) -> np.ndarray:
        """Pose of the floating base (pelvis) in world, (4, 4): the simulator's, standing in for the
        state estimate the controller runs on (its frame is the one of the commands, the head cloud
        and the planning model). The robot's own drifting estimate is :meth:`odometry_pose`."""
        d = self._data
        return pose_matrix(d.xmat[self._pelvis], d.xpos[self._pelvis])

    def odometry_pose(self) -> np.ndarray:
        """The robot's own estimate of its pelvis pose in world, (4, 4): leg odometry and the IMU with
        their drift (:class:`toro_envs.sensors.LegOdometry`; the world is the odometry frame at reset).

        Raises:
            ValueError: a readout made without an odometry.
        """
        if self._odometry is None:
            raise ValueError("this readout was made without an odometry (pass odometry= to RobotReadout)")
        return self._odometry()

    def base_se2(self) -> np.ndarray:
        """The pelvis pose of :meth:`pelvis_pose` in the floor plane, (x [m], y [m], yaw [rad])."""
        return matrix_to_se2(self.pelvis_pose())

    def joint_positions(self, names: Sequence[str]) -> np.ndarray:
        """Angles of the named hinge joints, (len(names),) [rad].

        Raises:
            ValueError: a name that is no joint of the model.
        """
        unknown = [n for n in names if n not in self._joint_qpos]
        if unknown:
            raise ValueError(f"unknown joint names {unknown}; joints are named as in DESIGN.md (e.g. 'r_elbow')")
        return self._data.qpos[[self._joint_qpos[n] for n in names]].copy()

    def configuration(self) -> np.ndarray:
        """The scene's ``qpos`` (nq,) as the robot knows it: its own joints (free joint included)
        as measured, every object joint at the model's default ``qpos0`` (objects are not known)."""
        q = self._model.qpos0.copy()
        q[self._robot_qpos] = self._data.qpos[self._robot_qpos]
        return q

    def tcp_pose(self) -> np.ndarray:
        """Pose of the right hand's TCP site in world, (4, 4)."""
        d = self._data
        return pose_matrix(d.site_xmat[self._tcp], d.site_xpos[self._tcp])

    def camera_pose(self) -> np.ndarray:
        """Pose of the head RGB-D camera in world, (4, 4) (MuJoCo camera frame: -z is the view axis)."""
        d = self._data
        return pose_matrix(d.cam_xmat[self._camera], d.cam_xpos[self._camera])

    def camera_pose_looking_at(self, point: np.ndarray) -> np.ndarray:
        """Pose (4, 4) in world the head camera would have with the neck turned to look at the world
        point ``point`` (3,) [m] (the look-at law of the neck servos, :func:`toro_envs.spatial.neck_angles`),
        the rest of the robot as it stands: forward kinematics of :meth:`configuration` on a scratch
        copy of the model's data (the simulation is not touched). The neck servo reaches it once it
        has settled."""
        m = self._model
        if self._scratch is None:
            self._scratch = mujoco.MjData(m)
        d = self._scratch
        d.qpos[:] = self.configuration()
        mujoco.mj_kinematics(m, d)
        d.qpos[self._neck_qpos] = neck_angles(d.xmat[self._torso].reshape(3, 3), d.xpos[self._neck],
                                              np.asarray(point, float), self._neck_range)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_camlight(m, d)  # the cameras' poses (not set by mj_kinematics)
        return pose_matrix(d.cam_xmat[self._camera], d.cam_xpos[self._camera])

    def finger_closure(self) -> float:
        """Mean flexion of the right hand's four fingers (thumb excluded) relative to their closed
        limit, in [0, 1] (0: open; about 1: closed on nothing)."""
        return float(np.mean(self._data.qpos[self._fingers] / self._finger_closed))

    def setpoints(self) -> Setpoints:
        """A copy of the controller targets in force (CoM, base orientation, hand poses)."""
        t = self._targets()
        return Setpoints(com=np.array(t.com, dtype=float), base_rot=np.array(t.base_rot, dtype=float),
                         hands=tuple(np.array(h, dtype=float) for h in t.hands))

    def self_spheres(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounding spheres of the robot's own collision geoms in world: centres (K, 3) [m] and
        radii (K,) [m] (e.g. to filter the robot's body out of its camera's cloud)."""
        return self._data.geom_xpos[self._self_geoms].copy(), self._model.geom_rbound[self._self_geoms].copy()

    def sole_corners_xy(self) -> np.ndarray:
        """Floor projections of both soles' corner sites (:data:`SOLE_CORNER_SITES`), (8, 2) [m]."""
        return self._data.site_xpos[self._corners, :2].copy()

    def planning_model(self) -> PlanningModel:
        """The scene model for a planner's collision checker (robot and tables; objects named to be
        ignored), the same object for the whole scene."""
        return self._planning
