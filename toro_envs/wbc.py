"""The action layer: TORO in MuJoCo under the balancing controller, one physics step at a time.

:class:`WholeBodyControl` owns nothing of the simulation loop's policy: it reads the MuJoCo state,
converts it to pinocchio's convention (:mod:`toro_envs.robot`), asks the pure controller of
:mod:`controllers` for torques, drives the finger and neck servos, and calls ``mj_step``. The
environments call :meth:`WholeBodyControl.apply` every physics step (1 kHz), between the policy's
action and the simulator; grip and gaze reach the servos once per env step through
:meth:`WholeBodyControl.set_grip` and :meth:`WholeBodyControl.look_at`, from the env's ``before_step``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np
from numba import njit

from controllers import BalancingConfig, BalancingController, FingerController, RobotState, Targets
from controllers.fingers import finger_targets
from toro_envs import constants as C
from toro_envs.robot import Robot, mj_to_pin_into
from toro_envs.spatial import neck_angles, pose_matrix

#: Joint damping outside the null space for the free (left) arm's joints [Nm s/rad]. Without a
#: Cartesian task for the free hand (``default_config(free_hand=True)``) its joints only move the CoM, so the null-space
#: projector removed most of its posture torque and the CoM compliance used the arm as a free mass: in a
#: 180 deg turn in place its shoulder abduction rose from 8 to 90 deg and the palm swung 0.6 m out (beside
#: a table it touched the top). With 20 Nm s/rad it rose to 14 deg (``benchmarks/bench_walking.py``'s
#: palm swing, README "Walking"); with the task it stays as damping of the arm's internal motion.
FREE_ARM_DAMPING = 20.0


#: The body the free hand's standing anchor moves with (:meth:`WholeBodyControl.anchor_free_hands`): the
#: torso, above the waist, so that the free hand's task holds the free arm's joints and leaves the waist,
#: which the carrying arm's reach uses, free.
FREE_HAND_ANCHOR_BODY = C.TORSO_BODY


def free_hand_tip() -> str:
    """The TCP site of the hand that does not carry the manipulation chain (``l_hand_tcp``)."""
    return next(tip for tip in C.TCP_SITES if tip != C.CHAIN_TIP)


def default_joint_damping() -> np.ndarray:
    """Per actuated joint (:data:`toro_envs.constants.BODY_JOINTS`): :data:`FREE_ARM_DAMPING` on the
    arm that does not carry the manipulation chain's tip, 0 elsewhere [Nm s/rad]."""
    chain_side = C.CHAIN_TIP.split("_", 1)[0]
    free = {f"{s}_{j}" for s in C.SIDES if s != chain_side for j in C.ARM_JOINTS}
    return np.array([FREE_ARM_DAMPING if j in free else 0.0 for j in C.BODY_JOINTS])


def default_config(free_hand: bool = False, **overrides) -> BalancingConfig:
    """The controller configuration for TORO (gains: TORO_SPEC.md ranges, damping ratio ~0.7; the
    free arm damped, :data:`FREE_ARM_DAMPING`).

    With ``free_hand`` the hand that does not carry the chain has the interaction compliance too
    (``hands``: the chain's tip first, then :func:`free_hand_tip`; the same gains), as the envs whose
    locomotion walks ask for it (:attr:`toro_envs.locomotion.Walk.holds_free_hand`). While walking it is
    held where it was relative to the body (:class:`toro_envs.locomotion.Walk`), so that it neither
    swings out nor creeps forward while the CoM compliance moves the body; standing, its target is its
    standing anchor (:meth:`WholeBodyControl.free_hand_targets`: where it was relative to the torso when
    the episode had settled), which moves with the torso, not with the hand. Without a walk there is
    no such task: behaviour cloning on ``TORO/Reach-v2`` no longer beat the baselines with it in every
    env (tests/test_learning.py)."""
    hands = (C.CHAIN_TIP, free_hand_tip()) if free_hand else (C.CHAIN_TIP,)
    return replace(BalancingConfig(actuated_joints=C.BODY_JOINTS, feet=C.SOLE_SITES, hands=hands,
                                   base_frame=C.BASE_BODY, joint_damping=default_joint_damping()), **overrides)


class WholeBodyControl:
    """TORO's MuJoCo model and data under the balancing controller.

    Args:
        model: a compiled model that contains TORO (see :func:`toro_envs.scene.build_scene`).
        data: its data.
        config: controller configuration; None: :func:`default_config`.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, config: BalancingConfig | None = None) -> None:
        self.model, self.data = model, data
        self.robot = Robot(model)
        self.pin_model = self.robot.pin_model(lock_fingers=True)
        self.smap = self.robot.state_map(self.pin_model)
        self.controller = BalancingController(self.pin_model, config or default_config(),
                                              torque_limits=self.robot.torque_limits)
        act = self.robot.finger_actuator_ids
        # the fingers' states (closure level, thumb rotation) side by side, for the compiled tick
        self._finger_state = np.zeros((len(C.SIDES), 2))
        self.fingers = {s: FingerController(np.zeros(6), model.actuator_ctrlrange[act[s], 1],
                                            state=self._finger_state[i]) for i, s in enumerate(C.SIDES)}
        self.foot_geoms = np.array([model.geom(f"{s}_foot_col").id for s in C.SIDES])
        self.corner_sites = np.array([[model.site(f"{s}_sole_{c}").id for c in ("fl", "fr", "br", "bl")]
                                      for s in C.SIDES])
        self.dt = float(model.opt.timestep)
        self.neck_target = np.zeros(2)
        self.grip = {s: 0.0 for s in C.SIDES}
        # the head's kinematics for look_at, looked up once
        self._neck_body, self._torso_body = model.body(C.NECK_BODY).id, model.body(C.TORSO_BODY).id
        self._neck_range = model.jnt_range[[model.joint(j).id for j in C.NECK_JOINTS]].copy()
        self.thumb_rot = {s: 0.0 for s in C.SIDES}
        self.last_tau = np.zeros(len(C.BODY_JOINTS))
        self._free_tcps = [model.site(h).id for h in self.controller.config.hands[1:]]  # the hands beyond the chain's
        self._anchor_body = model.body(FREE_HAND_ANCHOR_BODY).id
        self._free_anchor: np.ndarray | None = None  # (k, 4, 4) in the anchor body's frame: anchor_free_hands
        # what the compiled tick writes: ctrl addresses (body, neck, then each hand's fingers) and the
        # finger law's constants (open targets, span, largest level change per physics step)
        self._ctrl_idx = np.concatenate([self.robot.body_actuator_ids, self.robot.neck_actuator_ids,
                                         *(act[s] for s in C.SIDES)]).astype(np.intp)
        fingers = [self.fingers[s] for s in C.SIDES]
        self._finger_law = (np.array([f.open for f in fingers]), np.array([f.span for f in fingers]),
                            np.array([f.rate * self.dt for f in fingers]))
        self._finger_cmd = np.zeros((len(C.SIDES), 2))  # grip, thumb rotation per hand
        self._qpos, self._qvel, self._ctrl = data.qpos, data.qvel, data.ctrl  # views, fixed for data's life
        # geom id -> which sole it is, so that contacts() is one lookup over the contact list; a sole's
        # contact with another robot geom (the other foot, a shank: toro_envs.robot.SELF_CONTACT_PAIRS)
        # is no support and counts neither as a contact nor in the sole forces
        self._sole_of_geom = np.zeros((model.ngeom, len(C.SIDES)), dtype=bool)
        self._sole_of_geom[self.foot_geoms, np.arange(len(C.SIDES))] = True
        root = model.body_rootid[model.geom_bodyid]
        self._robot_geom = root == root[self.foot_geoms[0]]
        self._elliptic = model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
        # the state apply() hands the controller, rewritten in place every tick (no allocation)
        self._state = RobotState(np.empty(self.pin_model.nq), np.empty(self.pin_model.nv),
                                 np.zeros(len(C.SIDES), dtype=bool))
        self._forces = np.zeros(len(C.SIDES))
        sm, st = self.smap, self._state
        self._read_args = (sm.qpos_root, sm.qvel_root, sm.qpos_idx, sm.qvel_idx, self._sole_of_geom, self._robot_geom,
                           st.q, st.v, st.contacts)  # the constant arguments of the per-tick read, looked up once

    # --- reading the simulator ----------------------------------------------------------------
    def contacts(self) -> np.ndarray:
        """Which soles touch anything but the robot itself (the floor, a table's leg), (2,) bool (right, left)."""
        out = np.zeros(len(self.foot_geoms), dtype=bool)
        n = self.data.ncon
        if n:
            _sole_contacts(self.data.contact.geom, n, self._sole_of_geom, self._robot_geom, out)
        return out

    def sole_forces(self) -> np.ndarray:
        """Normal forces of the soles' contacts with anything but the robot in the last physics step, (2,)
        [N] (right, left): what TORO's ankle force/torque sensors measure of the ground, for touchdown
        detection."""
        out = np.zeros(len(self.foot_geoms))
        d = self.data
        if d.ncon:
            _sole_normal_forces(d.contact.geom, d.contact.efc_address, d.contact.dim, d.ncon, d.efc_force,
                                self._sole_of_geom, self._robot_geom, self._elliptic, out)
        return out

    def state(self, forces: bool = False) -> RobotState:
        """The robot state in pinocchio's convention; with ``forces`` also the soles' normal forces."""
        d = self.data
        return RobotState(*self.smap.from_mj(d.qpos, d.qvel), self.contacts(), self.sole_forces() if forces else None)

    def _read_state(self, forces: bool) -> RobotState:
        """:meth:`state` written into the buffers of ``self._state`` (the per-tick path of :meth:`apply`):
        the state conversion and the soles' contact flags in one compiled call."""
        d, st = self.data, self._state
        n = d.ncon
        _read_tick(self._qpos, self._qvel, d.contact.geom if n else _NO_CONTACTS, n, *self._read_args)
        st.foot_forces = self.sole_forces() if forces else None
        return st

    def support_corners(self) -> np.ndarray:
        """xy of the sole corners of the feet in contact, (4 k, 2) [m]."""
        contacts = self.contacts()
        sites = self.corner_sites[contacts].ravel() if np.any(contacts) else self.corner_sites.ravel()
        return self.data.site_xpos[sites, :2].copy()

    def hold_targets(self) -> Targets:
        """Targets that hold the current CoM, pelvis orientation, hand pose and posture."""
        ctrl = self.controller
        st = self.state()
        ctrl.kinematics(st.q)
        d = ctrl.data
        return Targets(com=d.com[0].copy(), base_rot=d.oMi[1].rotation.copy(),
                       hands=tuple(d.oMf[f].homogeneous.copy() for f in ctrl.hand_ids),
                       posture=st.q[ctrl.q_idx].copy())

    def anchor_free_hands(self) -> None:
        """Takes the standing anchor of the hands beyond the first (the free hand, :func:`default_config`):
        their TCP poses relative to the torso (:data:`FREE_HAND_ANCHOR_BODY`) as MuJoCo placed them in the
        last step. Called once per episode after the settling (:meth:`toro_envs.locomotion.Walk.reset`)."""
        body = pose_matrix(self.data.xmat[self._anchor_body], self.data.xpos[self._anchor_body])
        self._free_anchor = np.array([np.linalg.solve(body, pose_matrix(self.data.site_xmat[s], self.data.site_xpos[s]))
                                      for s in self._free_tcps]).reshape(-1, 4, 4)

    def free_hand_targets(self) -> tuple[np.ndarray, ...]:
        """World poses (4, 4) that hold the hands beyond the first at their standing anchor
        (:meth:`anchor_free_hands`) on the torso as it stands now: the anchor moves with the torso, not with
        the hand, so that a hand that the body's motion pushed off its place is pulled back to it.

        Anchoring on the torso keeps the waist to the carrying arm: on a 20 cm forward reach of the right
        hand standing (benchmarks/bench_free_hand_anchor.py) the torso anchor left the right TCP about as far
        from its goal as one hand task does (7.3 against 6.9 mm), the pelvis anchor (the free hand then held
        against the waist) 21 mm. Re-anchoring on the hand itself every env step (session 9) let the hand
        creep with every push: after a 0.5 s push it stood 8.8 cm from its place, with the anchor 1.1 mm
        (tests/test_walk.py).

        Raises:
            RuntimeError: the controller has a free hand and no anchor was taken yet.
        """
        if not self._free_tcps:
            return ()
        if self._free_anchor is None:
            raise RuntimeError("the free hand has no standing anchor: call WholeBodyControl.anchor_free_hands() "
                               "once the robot has settled (toro_envs.locomotion.Walk.reset does)")
        body = pose_matrix(self.data.xmat[self._anchor_body], self.data.xpos[self._anchor_body])
        return tuple(body @ rel for rel in self._free_anchor)

    # --- commands to the servos (written once per env step by the env's before_step) -----------
    def set_grip(self, grip: dict[str, float]) -> None:
        """Grip levels per hand side (``"r"``, ``"l"``) in [0, 1]; a side not given keeps its level."""
        unknown = set(grip) - set(C.SIDES)
        if unknown:
            raise ValueError(f"grip for unknown hand sides {sorted(unknown)}; valid sides: {list(C.SIDES)}")
        for side, level in grip.items():
            if not 0.0 <= float(level) <= 1.0:  # also refuses NaN
                raise ValueError(f"grip level for hand {side!r} must be in [0, 1] (0 open, 1 closed), got {level!r}")
            self.grip[side] = float(level)
            self._finger_cmd[C.SIDES.index(side), 0] = float(level)

    def look_at(self, point: np.ndarray) -> None:
        """Neck servo targets that point the head camera at a world point [m] (yaw, then pitch),
        clipped to the neck's joint ranges."""
        point = np.asarray(point, float)
        if point.shape != (3,) or not np.all(np.isfinite(point)):
            raise ValueError(f"the gaze point must be a finite world point of shape (3,) [m], got {point!r}")
        d = self.data
        self.neck_target = neck_angles(d.xmat[self._torso_body].reshape(3, 3), d.xpos[self._neck_body], point,
                                       self._neck_range)

    # --- one physics step ---------------------------------------------------------------------
    def apply(self, targets: Targets) -> np.ndarray:
        """Computes and writes the actuator controls for the current state (no stepping).

        Returns:
            the body-joint torques (25,) [N m].
        """
        controller = self.controller
        tau = controller.compute(self._read_state(controller.needs_foot_forces(targets.feet)), targets)
        cmd, thumb = self._finger_cmd, self.thumb_rot
        right, left = thumb["r"], thumb["l"]  # C.SIDES order
        if not (math.isfinite(right) and math.isfinite(left)):
            raise ValueError(f"thumb rotation targets must be finite [rad], got {thumb!r}")
        cmd[0, 1], cmd[1, 1] = right, left
        _write_tick(self._ctrl, self._ctrl_idx, tau, self.neck_target, self._finger_state, *self._finger_law, cmd)
        self.last_tau = tau
        return tau

    def step(self, targets: Targets, n: int = 1) -> None:
        """``n`` physics steps with the controller in the loop at every step."""
        for _ in range(n):
            self.apply(targets)
            mujoco.mj_step(self.model, self.data)


_NO_CONTACTS = np.zeros((0, 2), dtype=np.int32)  # d.contact.geom's type, for a tick without contacts


@njit(cache=True, nogil=True)
def _read_tick(qpos: np.ndarray, qvel: np.ndarray, geom: np.ndarray, n: int, a: int, b: int, qpos_idx: np.ndarray,
               qvel_idx: np.ndarray, sole_of_geom: np.ndarray, robot_geom: np.ndarray, q: np.ndarray, v: np.ndarray,
               contacts: np.ndarray) -> None:
    """The controller's state of a tick: pinocchio (q, v) from (qpos, qvel) (:meth:`StateMap.from_mj_into`,
    root addresses a, b) and which soles the first n contacts touch (``contacts``, (2,) bool; see
    :func:`_sole_contacts`)."""
    mj_to_pin_into(qpos, qvel, a, b, qpos_idx, qvel_idx, q, v)
    contacts[:] = False
    _sole_contacts(geom, n, sole_of_geom, robot_geom, contacts)


@njit(cache=True, nogil=True)
def _write_tick(ctrl: np.ndarray, idx: np.ndarray, tau: np.ndarray, neck: np.ndarray, finger_state: np.ndarray,
                finger_open: np.ndarray, finger_span: np.ndarray, finger_step: np.ndarray, cmd: np.ndarray) -> None:
    """The controls of a tick into ctrl at the addresses idx (body torques, neck targets, then each hand's
    finger targets after one step of :func:`controllers.fingers.finger_targets`, per hand: state (2,),
    law constants, command (grip, thumb rotation))."""
    k = 0
    for i in range(tau.shape[0]):
        ctrl[idx[k]] = tau[i]
        k += 1
    for i in range(neck.shape[0]):
        ctrl[idx[k]] = neck[i]
        k += 1
    out = np.empty(finger_open.shape[1])
    for s in range(finger_state.shape[0]):
        finger_targets(finger_state[s], finger_open[s], finger_span[s], finger_step[s], cmd[s, 0], cmd[s, 1], out)
        for i in range(out.shape[0]):
            ctrl[idx[k]] = out[i]
            k += 1


@njit(cache=True, nogil=True)
def _sole_contacts(geom: np.ndarray, n: int, sole_of_geom: np.ndarray, robot_geom: np.ndarray, out: np.ndarray) -> None:
    """out[s] |= any of the first n contacts (geom pairs, (ncon, 2)) involves sole s's geom and a geom that
    is not the robot's (``robot_geom``, (ngeom,) bool): a self-contact is no support."""
    for c in range(n):
        if robot_geom[geom[c, 0]] and robot_geom[geom[c, 1]]:
            continue
        for g in (geom[c, 0], geom[c, 1]):
            for s in range(out.shape[0]):
                if sole_of_geom[g, s]:
                    out[s] = True


@njit(cache=True, nogil=True)
def _sole_normal_forces(geom: np.ndarray, efc_address: np.ndarray, dim: np.ndarray, n: int, efc_force: np.ndarray,
                        sole_of_geom: np.ndarray, robot_geom: np.ndarray, elliptic: bool, out: np.ndarray) -> None:
    """out[s] += the normal force [N] of each of the first n contacts that involves sole s's geom and a
    geom that is not the robot's (``robot_geom``, (ngeom,) bool; self-contacts are left out).

    An elliptic cone's first constraint row of a contact is its normal force; a pyramidal cone's
    normal force is the sum of its 2 (dim - 1) edge rows (one row for a frictionless contact).
    """
    for c in range(n):
        adr = efc_address[c]
        if adr < 0 or (robot_geom[geom[c, 0]] and robot_geom[geom[c, 1]]):  # no constraint, or a self-contact
            continue
        if elliptic or dim[c] == 1:
            f = efc_force[adr]
        else:
            f = 0.0
            for r in range(2 * (dim[c] - 1)):
                f += efc_force[adr + r]
        for g in (geom[c, 0], geom[c, 1]):
            for s in range(out.shape[0]):
                if sole_of_geom[g, s]:
                    out[s] += f
