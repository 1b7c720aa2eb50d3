"""The TORO model against its data sheet (TORO_SPEC.md), MuJoCo against pinocchio, and the hand."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from reachability import MANIPULATION_CHAIN
from toro_envs import constants as C
from toro_envs.robot import TORO_SCENE_XML, TORO_XML, Robot, hand_parameters
from toro_envs.scene import ObjectSpec, SceneConfig, build_scene, place_on_table

# Independent copy of the data sheet (TORO_SPEC.md): joint -> (range [rad], torque [Nm]), right side.
DATASHEET = {
    "hip_roll": ((-1.571, 0.785), 176), "hip_pitch": ((-2.007, 1.571), 100),
    "thigh_rot": ((-2.094, 2.094), 100), "knee": ((-1.833, 1.833), 165),
    "ankle_roll": ((-0.340, 0.340), 50), "ankle_pitch": ((-0.78, 0.78), 165),
    "shoulder_pitch": ((-2.094, 2.094), 100), "shoulder_abd": ((-0.262, 3.142), 100),
    "upperarm_rot": ((-1.833, 1.833), 40), "elbow": ((0.0, 2.583), 40),
    "forearm_rot": ((-2.531, 2.060), 40), "wrist": ((-1.833, 1.833), 40),
}


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot()


def _geom_top(m: mujoco.MjModel, d: mujoco.MjData, g: int) -> float:
    center = d.geom_xpos[g] + d.geom_xmat[g].reshape(3, 3) @ m.geom_aabb[g, :3]
    return center[2] + np.abs(d.geom_xmat[g].reshape(3, 3)[2]) @ m.geom_aabb[g, 3:]


def test_mass_height_and_stand(robot: Robot) -> None:
    m = robot.mj_model
    d = mujoco.MjData(m)
    assert mujoco.mj_getTotalmass(m) == pytest.approx(76.0, rel=0.03)
    # Height with straight legs: top of the head above the soles.
    mujoco.mj_kinematics(m, d)
    sole = d.site("r_sole").xpos[2]
    robot_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] != 0]
    top = max(_geom_top(m, d, g) for g in robot_geoms)
    assert top - sole == pytest.approx(1.74, rel=0.03)
    # The stand keyframe: pelvis 1.09 m above flat soles, CoM over the middle of the feet.
    mujoco.mj_resetDataKeyframe(m, d, robot.stand_key)
    mujoco.mj_forward(m, d)
    soles = np.array([d.site(s).xpos for s in C.SOLE_SITES])
    assert d.body("pelvis").xpos[2] - soles[:, 2].mean() == pytest.approx(1.09, abs=1e-3)
    assert np.abs(soles[:, 2]).max() < 1e-3
    for s in C.SOLE_SITES:  # feet flat: sole z axis vertical
        assert d.site(s).xmat.reshape(3, 3)[2, 2] > 1 - 1e-6
    np.testing.assert_allclose(d.subtree_com[1][:2], soles[:, :2].mean(axis=0), atol=2e-3)
    assert abs(soles[0, 1] - soles[1, 1]) == pytest.approx(0.226, abs=1e-3)


def test_joints_ranges_torques(robot: Robot) -> None:
    m = robot.mj_model
    for s in C.SIDES:
        for j, (rng, torque) in DATASHEET.items():
            jn = f"{s}_{j}"
            np.testing.assert_allclose(m.joint(jn).range, rng, atol=1e-9, err_msg=jn)
            np.testing.assert_allclose(m.actuator(jn).ctrlrange, (-torque, torque), err_msg=jn)
            assert m.actuator(jn).trntype == mujoco.mjtTrn.mjTRN_JOINT
    np.testing.assert_allclose(m.joint("waist").range, (-2.094, 2.094))
    assert m.actuator("waist").ctrlrange[1] == 100
    np.testing.assert_allclose(m.joint("neck_yaw").range, (-1.571, 1.571))
    np.testing.assert_allclose(m.joint("neck_pitch").range, (-0.524, 1.571))
    # 25 torque drives (motors), 2 neck position servos, 6 finger motors per hand.
    motors = [m.actuator(i).name for i in range(m.nu) if m.actuator_biastype[i] == mujoco.mjtBias.mjBIAS_NONE]
    assert sorted(motors) == sorted(C.BODY_JOINTS)
    servos = {m.actuator(i).name for i in range(m.nu)} - set(motors)
    assert servos == set(C.NECK_JOINTS) | {a for s in C.SIDES for a in C.FINGER_ACTUATORS[s]}
    for i in range(m.nu):  # actuator names equal joint names
        assert m.joint(m.actuator_trnid[i, 0]).name == m.actuator(i).name
    for name in ("pelvis", "torso", "head"):
        m.body(name)
    for name in (*C.SOLE_SITES, *C.TCP_SITES):
        m.site(name)
    assert m.camera(C.HEAD_CAMERA).fovy[0] == pytest.approx(45.0)
    assert m.key(C.KEYFRAME).qpos.shape == (m.nq,)
    # Sensors: IMUs in torso and head, force/torque in each ankle.
    for name in ("torso_acc", "torso_gyro", "head_acc", "head_gyro", "r_ankle_force", "r_ankle_torque",
                 "l_ankle_force", "l_ankle_torque"):
        m.sensor(name)
    # Light distal joints carry enough armature not to chatter at 1 ms (TORO_SPEC.md).
    assert min(m.dof_armature[m.joint(j).dofadr[0]] for j in C.BODY_JOINTS) >= 0.02


def test_manipulation_chain_is_waist_and_right_arm(robot: Robot) -> None:
    """The one named chain (reachability) is DESIGN.md's: waist + right arm, pelvis to r_hand_tcp."""
    assert MANIPULATION_CHAIN.joints == ("waist",) + tuple(f"r_{j}" for j in C.ARM_JOINTS)
    assert (MANIPULATION_CHAIN.base, MANIPULATION_CHAIN.tip) == (C.BASE_BODY, C.TCP_SITES[0])
    m = robot.mj_model
    # The joints are the path from the pelvis to the hand, in order.
    path, body = [], m.site(MANIPULATION_CHAIN.tip).bodyid[0]
    while body != m.body(MANIPULATION_CHAIN.base).id:
        path += [m.joint(j).name for j in range(m.body_jntadr[body], m.body_jntadr[body] + m.body_jntnum[body])]
        body = m.body_parentid[body]
    assert tuple(reversed(path)) == MANIPULATION_CHAIN.joints


def test_head_camera_field_of_view(robot: Robot) -> None:
    m = robot.mj_model
    cam = m.camera(C.HEAD_CAMERA)
    w, h = m.cam_resolution[cam.id]
    fovx = 2 * np.degrees(np.arctan(np.tan(np.radians(cam.fovy[0]) / 2) * w / h))
    assert fovx == pytest.approx(58.0, abs=1.5)  # Xtion: 58 x 45 deg


@pytest.mark.parametrize("table", [None, "rect_table", "round_table"])
def test_random_torques_no_warning(table: str | None) -> None:
    """1 s of pseudo-random torques on every scene: no MuJoCo warning, state finite."""
    objects = ()
    scene = build_scene(SceneConfig(table=table))
    if table is not None:
        objects = (place_on_table("sphere", (0.04,), scene.table_frame, (-0.1, -0.2)),
                   place_on_table("box", (0.05, 0.06, 0.08), scene.table_frame, (-0.1, 0.0)),
                   place_on_table("cylinder", (0.03, 0.1), scene.table_frame, (-0.1, 0.2)))
        scene = build_scene(SceneConfig(table=table, objects=objects))
    m = scene.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    rng = np.random.default_rng(1)
    lo, hi = m.actuator_ctrlrange.T
    for step in range(1000):
        if step % 20 == 0:
            d.ctrl[:] = rng.uniform(lo, hi) * 0.3
        mujoco.mj_step(m, d)
    assert all(w.number == 0 for w in d.warning), [(i, w.number) for i, w in enumerate(d.warning) if w.number]
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))


def _random_state(m: mujoco.MjModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    qpos = m.qpos0.copy()
    qpos[0:3] = rng.normal(size=3)
    quat = rng.normal(size=4)
    qpos[3:7] = quat / np.linalg.norm(quat)
    for j in range(1, m.njnt):
        lo, hi = m.jnt_range[j]
        qpos[m.jnt_qposadr[j]] = rng.uniform(lo, hi)
    return qpos, rng.normal(size=m.nv)


def test_pinocchio_matches_mujoco(robot: Robot) -> None:
    """Mass, CoM, site Jacobians, mass matrix and bias forces agree to 1e-9 on 20 random states."""
    m = robot.mj_model
    d = mujoco.MjData(m)
    pm = robot.pin_full
    pd = pm.createData()
    smap = robot.state_map(pm)
    assert (pm.nq, pm.nv) == (m.nq, m.nv)
    rng = np.random.default_rng(0)
    mmj = np.zeros((m.nv, m.nv))
    for _ in range(20):
        d.qpos[:], d.qvel[:] = _random_state(m, rng)
        mujoco.mj_forward(m, d)
        q, v = smap.q_from_mj(d.qpos), smap.v_from_mj(d.qpos, d.qvel)
        t = smap.velocity_transform(d.qpos)
        mp = pin.crba(pm, pd, q)
        mp = np.triu(mp) + np.triu(mp, 1).T
        mujoco.mj_fullM(m, d, mmj)
        np.testing.assert_allclose(t.T @ mp @ t, mmj, atol=1e-9)
        # MuJoCo's free-joint linear acceleration is world-frame: zero there is -w x v in pinocchio's.
        a0 = np.zeros(pm.nv)
        a0[0:3] = -np.cross(v[3:6], v[0:3])
        np.testing.assert_allclose(t.T @ pin.rnea(pm, pd, q, v, a0), d.qfrc_bias, atol=1e-9)
        np.testing.assert_allclose(pin.centerOfMass(pm, pd, q), d.subtree_com[1], atol=1e-9)
        assert pd.mass[0] == pytest.approx(mujoco.mj_getTotalmass(m), abs=1e-9)
        pin.computeJointJacobians(pm, pd, q)
        pin.updateFramePlacements(pm, pd)
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        for site in (*C.SOLE_SITES, *C.TCP_SITES):
            fid = pm.getFrameId(site)
            jac = pin.getFrameJacobian(pm, pd, fid, pin.LOCAL_WORLD_ALIGNED)
            mujoco.mj_jacSite(m, d, jp, jr, m.site(site).id)
            np.testing.assert_allclose(jac @ t, np.vstack([jp, jr]), atol=1e-9, err_msg=site)
            np.testing.assert_allclose(pd.oMf[fid].translation, d.site(site).xpos, atol=1e-9)
            np.testing.assert_allclose(pd.oMf[fid].rotation, d.site(site).xmat.reshape(3, 3), atol=1e-9)


def test_state_map_round_trip_and_reduced_model(robot: Robot) -> None:
    m = robot.mj_model
    pm = robot.pin_model(lock_fingers=True)
    assert pm.nv == 6 + len(C.BODY_JOINTS) + len(C.NECK_JOINTS)
    assert all(pm.existJointName(j) for j in C.BODY_JOINTS + C.NECK_JOINTS)
    smap = robot.state_map(pm)
    rng = np.random.default_rng(3)
    qpos, qvel = _random_state(m, rng)
    q, v = smap.q_from_mj(qpos), smap.v_from_mj(qpos, qvel)
    qpos2, qvel2 = qpos.copy(), qvel.copy()
    qpos2[smap.qpos_idx] = 0.0
    smap.to_mj(q, v, qpos2, qvel2)
    np.testing.assert_allclose(qpos2, qpos, atol=1e-12)
    np.testing.assert_allclose(qvel2, qvel, atol=1e-12)
    # The reduced model is the full one with the fingers locked open.
    full = robot.pin_full
    qm = qpos.copy()
    for s in C.SIDES:
        for j in C.FINGER_JOINTS[s]:
            qm[m.joint(j).qposadr[0]] = 0.0
    q_full = robot.state_map(full).q_from_mj(qm)
    np.testing.assert_allclose(pin.centerOfMass(pm, pm.createData(), q),
                               pin.centerOfMass(full, full.createData(), q_full), atol=1e-12)


def test_hand_numerics_match_geometry(robot: Robot) -> None:
    m = robot.mj_model
    hp = hand_parameters(m)
    assert hp == hand_parameters()  # the same numbers from the bare robot file
    assert 0.10 <= hp["hand_max_opening"] <= 0.12
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    # The TCP lies hand_tcp_depth in front of the palm surface, along the TCP z axis.
    tcp = d.site("r_hand_tcp")
    pad = d.geom("r_palm_pad")
    offset = tcp.xmat.reshape(3, 3).T @ (tcp.xpos - pad.xpos)
    assert offset[2] == pytest.approx(hp["hand_tcp_depth"], abs=1e-3)  # pad centred on the palm surface
    # Closing direction x: the fingers sit at +x of the TCP, the thumb at -x.
    for name, sign in (("r_index_prox", 1), ("r_little_prox", 1), ("r_thumb_base", -1)):
        rel = tcp.xmat.reshape(3, 3).T @ (d.body(name).xpos - tcp.xpos)
        assert np.sign(rel[0]) == sign, name


def _fixed_base_spec() -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_file(str(TORO_SCENE_XML))
    spec.delete(spec.body("pelvis").first_joint())
    spec.delete(spec.key(C.KEYFRAME))
    return spec


@pytest.fixture(scope="module")
def grasp_arm_pose() -> np.ndarray:
    """Waist + right-arm angles that put the hand palm-down at (0.40, -0.20, 0.95)."""
    from scipy.optimize import least_squares

    m = _fixed_base_spec().compile()
    d = mujoco.MjData(m)
    adr = np.array([m.joint(j).qposadr[0] for j in C.CHAIN_JOINTS])
    ids = [m.joint(j).id for j in C.CHAIN_JOINTS]
    tcp = m.site(C.CHAIN_TIP).id

    def residual(x: np.ndarray) -> np.ndarray:
        d.qpos[adr] = x
        mujoco.mj_kinematics(m, d)
        rot = d.site_xmat[tcp].reshape(3, 3)
        return np.concatenate([d.site_xpos[tcp] - (0.40, -0.20, 0.95), 0.3 * (rot[:, 2] - (0, 0, -1)),
                               0.3 * (rot[:, 0] - (1, 0, 0))])

    lo, hi = m.jnt_range[ids].T
    rng = np.random.default_rng(0)
    best = min((least_squares(residual, rng.uniform(lo, hi) * 0.5, bounds=(lo, hi)) for _ in range(8)),
               key=lambda s: s.cost)
    assert best.cost < 1e-10
    return best.x


@pytest.mark.parametrize("kind,size", [("sphere", (0.035,)), ("box", (0.06, 0.07, 0.06)),
                                       ("cylinder", (0.03, 0.10))])
def test_hand_holds_object(kind: str, size: tuple[float, ...], grasp_arm_pose: np.ndarray) -> None:
    """Base fixed, hand palm-down: a 0.2 kg object, closed on by the finger motors alone, stays for 2 s."""
    spec = _fixed_base_spec()
    m0 = spec.compile()
    d0 = mujoco.MjData(m0)
    adr = np.array([m0.joint(j).qposadr[0] for j in C.CHAIN_JOINTS])
    d0.qpos[adr] = grasp_arm_pose
    mujoco.mj_kinematics(m0, d0)
    tcp_pos, tcp_rot = d0.site("r_hand_tcp").xpos.copy(), d0.site("r_hand_tcp").xmat.reshape(3, 3).copy()
    body = spec.worldbody.add_body(name="obj", pos=tcp_pos)
    if kind == "cylinder":  # axis across the closing direction (along TCP y)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, (tcp_rot @ np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]]).T).flatten())
        body.quat = quat
    body.add_freejoint(name="obj_free")
    body.gravcomp = 1.0  # floats while the hand closes, then gravity is switched on
    gtype = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "box": mujoco.mjtGeom.mjGEOM_BOX,
             "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER}[kind]
    half = ObjectSpec(kind, size).mj_size()
    body.add_geom(type=gtype, size=half, mass=0.2, friction=[1.0, 0.02, 0.001], condim=4)
    m = spec.compile()
    d = mujoco.MjData(m)
    d.qpos[adr] = grasp_arm_pose
    mujoco.mj_forward(m, d)
    fingers = np.array([m.actuator(a).id for a in C.FINGER_ACTUATORS["r"]])
    closed = m.actuator_ctrlrange[fingers, 1].copy()
    closed[0] = 0.0  # thumb rotation stays in opposition
    bq = np.array([m.joint(j).qposadr[0] for j in C.BODY_JOINTS])
    bv = np.array([m.joint(j).dofadr[0] for j in C.BODY_JOINTS])
    ba = np.array([m.actuator(j).id for j in C.BODY_JOINTS])
    q_hold = d.qpos[bq].copy()
    limit = m.actuator_ctrlrange[ba, 1]
    obj = m.body("obj").id
    for step in range(3000):
        m.body_gravcomp[obj] = 1.0 if step < 1000 else 0.0
        d.ctrl[fingers] = min(1.0, step / 800) * closed
        # Joint-space PD with gravity compensation holds the arm; the fingers do the grasping.
        tau = 200.0 * (q_hold - d.qpos[bq]) - 10.0 * d.qvel[bv] + d.qfrc_bias[bv]
        d.ctrl[ba] = np.clip(tau, -limit, limit)
        mujoco.mj_step(m, d)
        if step == 999:
            start = d.xpos[obj].copy()
    moved = np.linalg.norm(d.xpos[obj] - start)
    assert moved < 0.02, f"{kind} slipped {moved * 1000:.1f} mm in 2 s"
    assert np.linalg.norm(d.xpos[obj] - d.site("r_hand_tcp").xpos) < 0.03
    assert all(w.number == 0 for w in d.warning)


def test_robot_file_alone_compiles() -> None:
    m = mujoco.MjModel.from_xml_path(str(TORO_XML))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    for _ in range(10):
        mujoco.mj_step(m, d)
    assert np.all(np.isfinite(d.qpos))
