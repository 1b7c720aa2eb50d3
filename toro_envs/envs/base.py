"""Base class of the TORO environments: scene, action layer, observations, rendering.

Follows Gymnasium's ``MujocoEnv`` conventions (``reset_model``-like hooks, ``render_mode``,
``EzPickle``) but compiles a new scene at every reset, because the object kind, the table and its
height are randomized per episode. Physics runs at 1 kHz with the balancing controller in the loop
at every physics step (DESIGN.md "Time"); one env step is ``dt`` (20 ms by default, the ``control_dt``
argument). An action becomes one :class:`toro_envs.command.Command` that :meth:`ToroEnv.before_step`
applies once per env step, before the physics substeps.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from controllers import Targets, support_margin, support_polygon
from toro_envs import constants as C
from toro_envs.command import Command
from toro_envs.readout import RobotReadout
from toro_envs.scene import Scene, SceneConfig, build_scene
from toro_envs.sensors import CLOUD_RENDERINGS, XTION_FPS, DepthNoise, FrameClock, HeadCamera, LegOdometry, fixed_size
from toro_envs.spatial import matrix_to_se2, pose_matrix, quat_to_mat, quat_wxyz, rotvec_to_mat, se2_to_matrix
from toro_envs.wbc import WholeBodyControl, default_config

OBS_MODES = ("state", "pointcloud", "rgbd")
ACTION_MODES = ("hand_delta", "wbc_setpoint")
RENDER_MODES = ("human", "rgb_array", "depth_array")

#: Bound of the flat observation entries (finite, far beyond physical values).
OBS_BOUND = 1e4
#: MuJoCo's physics step (``timestep`` of assets/toro/toro.xml) [s].
PHYSICS_DT = 1e-3
#: Default pelvis height below which the robot has fallen [m] (``fall_height``).
FALL_HEIGHT = 0.7
#: Torso tilt from the vertical beyond which the robot has fallen [rad] (``"fall_torso_tilt"``).
FALL_TILT = 0.6
#: Horizontal distance of the CoM outside the support polygon of both soles (their corners, whether
#: touching or not) beyond which the robot has fallen [m] (``"fall_com_outside_support"``): a collapse
#: that keeps the pelvis above ``fall_height`` and only the feet on the floor.
FALL_COM_OUTSIDE = 0.15
#: The termination reason of a fall while the locomotion layer walks (``info["fall_check"]`` names
#: the check that fired); it starts with ``"fall"`` like the other falls.
FALL_WHILE_WALKING = "fall_while_walking"
#: Default box the ``hand_delta`` hand target stays in, (lo, hi) (x, y, z) [m] in the pelvis' yaw frame with
#: its origin at the pelvis (``workspace_box``).
WORKSPACE_BOX = ((-0.2, -0.9, -0.7), (0.9, 0.5, 0.7))
#: Points of the head camera's clouds at or below this world height [m] are the floor's and left out.
FLOOR_CLEARANCE = 0.02
#: Size of the proprioceptive part of every observation (see ToroEnv docs).
PROPRIO_DIM = 25 + 2 + 25 + 13 + 6 + 10 + 7 + 3


def _check_choice(name: str, value: Any, valid: tuple) -> None:
    if value not in valid:
        raise ValueError(f"{name}={value!r} is not valid; valid values: {', '.join(map(repr, valid))}")


def check_number(name: str, value: Any, unit: str, low: float | None = None, strict: bool = False) -> None:
    """Raises ValueError naming ``name`` unless ``value`` is a finite real number, and, with ``low``, at least
    ``low`` (above it with ``strict``); ``unit`` names its unit in the message (e.g. ``"m"``, ``"(a reward
    weight)"``). A NaN or a wrong sign would otherwise pass the comparisons that use it silently."""
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) and np.isfinite(value)
    if ok and low is not None:
        ok = value > low if strict else value >= low
    if not ok:
        bound = "" if low is None else f" {'>' if strict else '>='} {low:g}"
        raise ValueError(f"{name} must be a finite number{bound} {unit}, got {value!r}")


class TableSemantics(Mapping):
    """The table's stored semantic information, a read-only mapping with the entries of
    :meth:`ToroEnv.table_info`.

    A Mapping, not a dict, so that Gymnasium's vector envs keep it whole, one per sub-env (they stack
    a dict's entries key by key, which fails for arrays whose shape differs between tables, e.g.
    ``base_candidates``: 20 for ``rect_table``, 16 for ``round_table``).
    """

    def __init__(self, **entries: Any) -> None:
        self._entries = entries

    def __getitem__(self, key: str) -> Any:
        return self._entries[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"TableSemantics({self._entries!r})"


@dataclass
class EpisodeState:
    """Per-episode bookkeeping of a :class:`ToroEnv`."""

    scene: Scene
    base_se2: np.ndarray  # the pelvis pose the episode started from (x, y, yaw)
    stand_posture: np.ndarray  # (25,) null-space posture of the stand keyframe
    com0: np.ndarray = field(default_factory=lambda: np.zeros(3))  # CoM target of quiet standing (3,), set by _hold
    steps: int = 0


class ToroEnv(gym.Env, EzPickle):
    """TORO standing under the balancing controller; subclasses add the task.

    Observations (``obs_mode``):
        * ``"state"``: flat Box = proprioception (below) + the task's goal + the task's privileged
          state (e.g. the object's pose and size).
        * ``"pointcloud"``: Dict(state = proprioception + goal, points = (N, 3) float32 world-frame
          head-camera cloud with the Xtion noise model, floor removed, mask = (N,) valid points,
          frame_age), no object pose.
        * ``"rgbd"``: Dict(state = proprioception + goal, rgb = (240, 320, 3) uint8,
          depth = (240, 320) float32 [m], frame_age), no object pose.

    The camera runs at its own rate (``camera_fps``, the Xtion's 30 Hz by default): a frame is
    captured at the first env step at or after each tick k / ``camera_fps`` of the episode's clock
    (at 30 Hz and 20 ms steps on 3 of every 5 steps, :class:`toro_envs.sensors.FrameClock`), at
    reset and after a relocation. Between frames the camera entries repeat the last frame;
    ``frame_age`` (1,) float64 is the time since its capture [s] (0 on a fresh frame). The state part
    is always fresh. ``pointcloud`` renders depth alone; ``rgbd`` both images from one scene update.

    Proprioception (``PROPRIO_DIM`` = 91): body joint angles (25) and neck angles (2) [rad]; body
    joint velocities (25) [rad/s]; pelvis position (3) [m], quaternion (w, x, y, z) (4), linear
    (3) [m/s] and angular (3) [rad/s] velocity in world; CoM position and velocity (6); right TCP
    position (3), quaternion (4) and linear velocity (3); the controller's hand target position and
    quaternion (7); grip level in [0, 1] and the two foot contacts (3).

    Actions (``action_mode``):
        * ``"hand_delta"``: Box[-1, 1]^7 float32: (dx, dy, dz) x ``hand_step`` [m] and
          (rx, ry, rz) x ``hand_rot_step`` [rad] in world, increments of the right hand's
          compliance target, and a grip command (-1 open, +1 closed). Values outside [-1, 1] are
          clipped; the target stays within ``target_leash`` of the actual TCP and inside a box
          around the pelvis.
        * ``"wbc_setpoint"``: Dict of absolute targets (the paper's planner-controller interface,
          Sec. V-C): ``com`` (3) [m], ``com_quat`` (4, w-first) CoM-frame orientation, ``hand_pos``
          (3), ``hand_quat`` (4), ``hand_vel`` (6) feed-forward twist, ``posture`` (7) null-space
          angles of the chain (waist + right arm), ``grip`` (1) in [0, 1], ``gaze`` (3) world point
          the head looks at. ``grip`` is clipped to [0, 1] and ``posture`` to the joint ranges.

    Either mode becomes one :class:`toro_envs.command.Command` (body targets, grip per hand, gaze,
    base goal), applied by :meth:`before_step` once per env step before the physics substeps.

    Arguments:
        obs_mode, action_mode, render_mode: see above; render modes ``rgb_array``,
            ``depth_array`` (EGL offscreen) and ``human`` (MuJoCo's viewer; needs a display).
        control_dt: env step [s] (multiple of the 1 ms physics step); read it back as ``env.unwrapped.dt``.
        pointcloud_size: N of the fixed-size cloud.
        sensor_noise: scale of the Xtion noise model (0: noiseless).
        width, height: size of rendered frames [px].
        settle_time: simulated time the robot stands under the controller at reset [s].
        hand_step, hand_rot_step: scale of the ``hand_delta`` increments [m], [rad] per step.
        target_leash: largest distance of the hand target from the actual TCP [m].
        reset_noise_scale: uniform perturbation of the waist and arm angles at reset [rad].
        camera_fps: the head camera's frame rate in the ``pointcloud``/``rgbd`` observations [Hz]
            (see above); None: frames only at reset and after a relocation, for a scripted policy
            that takes its clouds on demand from :meth:`head_pointcloud`.
        fall_height: the pelvis below this height [m] ends the episode (``"fall_pelvis_height"``). The
            other fall checks: a robot geom other than the soles on the floor (``"fall_body_contact"``),
            the torso tilted beyond ``FALL_TILT`` (``"fall_torso_tilt"``), the CoM beyond
            ``FALL_COM_OUTSIDE`` outside the soles' support polygon (``"fall_com_outside_support"``).
            A fall while a walk is under way ends the episode as ``"fall_while_walking"``
            (``FALL_WHILE_WALKING``); every fall puts the check that fired in ``info["fall_check"]``.
        workspace_box: (lo, hi) corners (x, y, z) [m] of the box the ``hand_delta`` hand target stays
            in, in the pelvis' yaw frame with its origin at the pelvis.
        pointcloud_rendering: how the ``pointcloud`` observation's cloud is made, a name of
            :data:`toro_envs.sensors.CLOUD_RENDERINGS`: ``"exact"`` (default) the cloud of
            :meth:`head_pointcloud` (320 x 240, every pixel's noise, then N points); ``"fast"`` a
            160 x 120 depth frame of coarser primitives whose N pixels are drawn before their noise
            (:meth:`toro_envs.sensors.HeadCamera.sampled_points`), for learning. The expert's on-demand
            clouds (:meth:`head_pointcloud`) are the exact ones in either case.

    Attributes:
        readout: what the robot knows of itself in the current scene (a read-only
            :class:`~toro_envs.readout.RobotReadout`, made anew at every reset): joint angles,
            pelvis, TCP and camera poses, finger closure, controller targets, its own collision
            spheres, the sole corners and the planning model. None before the first reset.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 50}
    #: Subclasses: size of the goal part of the observation (always visible).
    goal_dim = 0
    #: Subclasses: size of the privileged part (``state`` mode only).
    privileged_dim = 0
    #: Subclasses: extra entries of the hand_delta action (e.g. base relocation).
    extra_action_dim = 0
    #: Subclasses: the keys ``reset(options=...)`` accepts (they fix what is otherwise randomized).
    reset_options: tuple[str, ...] = ()

    def __init__(self, obs_mode: str = "state", action_mode: str = "hand_delta", render_mode: str | None = None,
                 control_dt: float = 0.02, pointcloud_size: int = 8192, sensor_noise: float = 1.0,
                 width: int = 480, height: int = 360, settle_time: float = 0.1, hand_step: float = 0.01,
                 hand_rot_step: float = 0.05, target_leash: float = 0.15, reset_noise_scale: float = 0.005,
                 camera_fps: float | None = XTION_FPS, fall_height: float = FALL_HEIGHT,
                 workspace_box: tuple[tuple[float, float, float], tuple[float, float, float]] = WORKSPACE_BOX,
                 pointcloud_rendering: str = "exact") -> None:
        # Subclasses call EzPickle.__init__ again with all their arguments (pickling re-creates them).
        EzPickle.__init__(self, obs_mode=obs_mode, action_mode=action_mode, render_mode=render_mode,
                          control_dt=control_dt, pointcloud_size=pointcloud_size, sensor_noise=sensor_noise,
                          width=width, height=height, settle_time=settle_time, hand_step=hand_step,
                          hand_rot_step=hand_rot_step, target_leash=target_leash,
                          reset_noise_scale=reset_noise_scale, camera_fps=camera_fps, fall_height=fall_height,
                          workspace_box=workspace_box, pointcloud_rendering=pointcloud_rendering)
        _check_choice("obs_mode", obs_mode, OBS_MODES)
        _check_choice("action_mode", action_mode, self.action_modes())
        if render_mode is not None:
            _check_choice("render_mode", render_mode, RENDER_MODES)
            if render_mode == "human" and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
                raise ValueError("render_mode='human' needs a display (DISPLAY is not set); use 'rgb_array'")
        self.frame_skip = int(round(control_dt / PHYSICS_DT))
        if self.frame_skip < 1 or abs(self.frame_skip * PHYSICS_DT - control_dt) > 1e-9:
            raise ValueError(f"control_dt must be a positive multiple of the 1 ms physics step, got {control_dt!r}")
        if pointcloud_size < 1:
            raise ValueError(f"pointcloud_size must be >= 1, got {pointcloud_size!r}")
        if not (np.isfinite(sensor_noise) and sensor_noise >= 0):
            raise ValueError(f"sensor_noise must be >= 0, got {sensor_noise!r}")
        check_number("settle_time", settle_time, "[s]", low=0.0)
        for name, value, unit in (("hand_step", hand_step, "[m]"), ("hand_rot_step", hand_rot_step, "[rad]"),
                                  ("target_leash", target_leash, "[m]"), ("width", width, "[px]"),
                                  ("height", height, "[px]")):
            check_number(name, value, unit, low=0.0, strict=True)
        self.obs_mode, self.action_mode, self.render_mode = obs_mode, action_mode, render_mode
        self._dt = float(control_dt)
        self.pointcloud_size = pointcloud_size
        _check_choice("pointcloud_rendering", pointcloud_rendering, tuple(CLOUD_RENDERINGS))
        self.pointcloud_rendering = CLOUD_RENDERINGS[pointcloud_rendering]
        self.noise = DepthNoise(scale=sensor_noise)
        self.width, self.height = width, height
        self.settle_time = settle_time
        self.hand_step, self.hand_rot_step, self.target_leash = hand_step, hand_rot_step, target_leash
        if not (np.isfinite(reset_noise_scale) and 0 <= reset_noise_scale <= 0.05):
            raise ValueError(f"reset_noise_scale must lie in [0, 0.05] rad, got {reset_noise_scale!r}")
        self.reset_noise_scale = reset_noise_scale
        self.camera_fps = camera_fps
        self._frames = FrameClock(camera_fps, self._dt)
        if not (np.isfinite(fall_height) and fall_height >= 0):
            raise ValueError(f"fall_height must be a height >= 0 m, got {fall_height!r}")
        self.fall_height = float(fall_height)
        box = np.asarray(workspace_box, dtype=float)
        if box.shape != (2, 3) or not np.all(box[0] < box[1]):
            raise ValueError(f"workspace_box must be (lo, hi) corners (x, y, z) [m], lo < hi; got {workspace_box!r}")
        self.workspace_box = box
        self._camera_obs: dict | None = None
        self.observation_space = self._make_observation_space()
        self.action_space = self._make_action_space()
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self.wbc: WholeBodyControl | None = None
        self.targets: Targets | None = None
        #: The locomotion layer (:mod:`toro_envs.locomotion`) that takes the commands' base goals; None: none.
        self.locomotion = None
        self.episode: EpisodeState | None = None
        self.readout: RobotReadout | None = None
        self._camera: HeadCamera | None = None
        self._rgb_camera: HeadCamera | None = None
        self._obs_camera: HeadCamera | None = None
        #: The robot's own pose estimate (:class:`toro_envs.sensors.LegOdometry`, read through
        #: ``readout.odometry_pose()``), made anew at every reset; None before the first.
        self.odometry: LegOdometry | None = None
        self._renderer: mujoco.Renderer | None = None
        self._viewer = None
        self._sensor_rng = np.random.default_rng()

    @property
    def dt(self) -> float:
        """One env step [s] (``control_dt``; Gymnasium's ``MujocoEnv.dt``)."""
        return self._dt

    # --- spaces ---------------------------------------------------------------------------------
    @classmethod
    def action_modes(cls) -> tuple[str, ...]:
        return ACTION_MODES

    def _make_observation_space(self) -> spaces.Space:
        # Finite bounds far beyond anything physical (positions in m, velocities in m/s or rad/s).
        visible = PROPRIO_DIM + self.goal_dim
        if self.obs_mode == "state":
            n = visible + self.privileged_dim
            return spaces.Box(-OBS_BOUND, OBS_BOUND, (n,), dtype=np.float64)
        state = spaces.Box(-OBS_BOUND, OBS_BOUND, (visible,), dtype=np.float64)
        age = spaces.Box(0.0, OBS_BOUND, (1,), dtype=np.float64)
        if self.obs_mode == "pointcloud":
            n = self.pointcloud_size
            return spaces.Dict({"state": state, "points": spaces.Box(-100.0, 100.0, (n, 3), dtype=np.float32),
                                "mask": spaces.MultiBinary(n), "frame_age": age})
        return spaces.Dict({"state": state, "rgb": spaces.Box(0, 255, (240, 320, 3), dtype=np.uint8),
                            "depth": spaces.Box(0.0, 10.0, (240, 320), dtype=np.float32), "frame_age": age})

    def _setpoint_space(self) -> dict[str, spaces.Space]:
        inf = np.inf
        return {"com": spaces.Box(-inf, inf, (3,), np.float64), "com_quat": spaces.Box(-1, 1, (4,), np.float64),
                "hand_pos": spaces.Box(-inf, inf, (3,), np.float64),
                "hand_quat": spaces.Box(-1, 1, (4,), np.float64),
                "hand_vel": spaces.Box(-inf, inf, (6,), np.float64),
                "posture": spaces.Box(-np.pi, np.pi, (7,), np.float64),
                "grip": spaces.Box(0.0, 1.0, (1,), np.float64), "gaze": spaces.Box(-inf, inf, (3,), np.float64)}

    def _make_action_space(self) -> spaces.Space:
        if self.action_mode == "wbc_setpoint":
            return spaces.Dict(self._setpoint_space())
        return spaces.Box(-1.0, 1.0, (7 + self.extra_action_dim,), dtype=np.float32)

    # --- task hooks (subclasses) ------------------------------------------------------------------
    def _scene_config(self, rng: np.random.Generator) -> tuple[SceneConfig, np.ndarray]:
        """The episode's scene and the pelvis start pose (x, y, yaw) in world."""
        return SceneConfig(table=None), np.zeros(3)

    def _reset_task(self, rng: np.random.Generator) -> None:
        """Called after the scene is built and the robot settled."""

    def _goal_obs(self) -> np.ndarray:
        return np.zeros(0)

    def _privileged_obs(self) -> np.ndarray:
        return np.zeros(0)

    def _before_substep(self, k: int) -> None:
        """Called before each physics step of an env step (e.g. to apply pushes)."""

    def _base_goal(self, extra: np.ndarray | dict) -> np.ndarray | None:
        """The base goal (x, y, yaw) of the task-specific part of the action (the ``hand_delta``
        entries after the seventh, or the validated ``wbc_setpoint`` dict), or None."""
        return None

    def _reward(self, action: Any) -> tuple[float, dict[str, float]]:
        return 0.0, {}

    def _evaluate(self) -> dict[str, Any]:
        """Task success and friends, computed once per step (used by reward and info)."""
        return {"success": False}

    #: Default gaze point in the pelvis frame (x ahead, y left) [m]: the right hand's work area.
    gaze_xy = (0.38, -0.12)

    def gaze_point(self) -> np.ndarray:
        """Where the head looks by default: the table top in front of the right hand (where the
        paper's robot looks for the object after localising the table by its marker), or the floor
        1 m ahead without a table. ``wbc_setpoint`` actions set the gaze explicitly."""
        sc = self.episode.scene
        base = se2_to_matrix(*self.base_se2())
        if sc.table is None:
            return base[:3, 3] * (1, 1, 0) + base[:3, 0] * 1.0
        point = base[:3, :3] @ np.array([*self.gaze_xy, 0.0]) + base[:3, 3]
        point[2] = sc.table_height
        return point

    # --- reset ----------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._options = dict(options or {})
        unknown = set(self._options) - set(self.reset_options)
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; valid options: {list(self.reset_options)}")
        rng = self.np_random
        self._sensor_rng = np.random.default_rng(rng.integers(2**63))
        config, base = self._scene_config(rng)
        scene = build_scene(config)
        self._load_scene(scene, base, rng)
        self._reset_task(rng)
        if self.locomotion is not None:
            self.locomotion.reset(self)
        self._evaluation = self._evaluate()
        return self._get_obs(), self._get_reset_info()

    def _get_reset_info(self) -> dict[str, Any]:
        return {"table": self.table_info(), "base_se2": self.episode.base_se2.copy()}

    def _load_scene(self, scene: Scene, base_se2: np.ndarray, rng: np.random.Generator) -> None:
        """Compiles, places the robot at ``base_se2`` in ``stand`` (arm and waist angles perturbed by
        up to ``reset_noise_scale``) and lets it settle."""
        for cam in (self._camera, self._rgb_camera, self._obs_camera):
            if cam is not None:
                cam.close()
        self._camera = self._rgb_camera = self._obs_camera = None
        self._camera_obs = None  # the first observation of the episode has a fresh frame
        self._frames.reset()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.model = m = scene.model
        self.data = d = mujoco.MjData(m)
        self._look_up_ids()
        mujoco.mj_resetDataKeyframe(m, d, m.key(C.KEYFRAME).id)
        self._place_robot(base_se2)
        # the free hand's Cartesian task where the locomotion walks (toro_envs.wbc.default_config)
        self.wbc = WholeBodyControl(m, d, default_config(free_hand=getattr(self.locomotion, "holds_free_hand", False)))
        self.robot_geoms = np.flatnonzero(m.body_rootid[m.geom_bodyid] == self._pelvis)
        self.foot_geoms = self.wbc.foot_geoms
        self.floor_geom = m.geom("floor").id
        # robot geoms other than the soles: touching the floor with one is a fall
        self._fall_geom = np.zeros(m.ngeom, dtype=bool)
        self._fall_geom[np.setdiff1d(self.robot_geoms, self.foot_geoms)] = True
        posture = self.stand_qpos[self._body_qpos].copy()
        upper = self._upper_qpos  # waist and arms: the legs stay as they are so the feet stay flat
        d.qpos[upper] += rng.uniform(-1, 1, len(upper)) * self.reset_noise_scale
        mujoco.mj_forward(m, d)
        self.readout = RobotReadout(m, d, lambda: self.targets, odometry=lambda: self.odometry.pose.copy())
        self.episode = EpisodeState(scene=scene, base_se2=np.asarray(base_se2, float).copy(),
                                    stand_posture=posture.copy())
        self._hold()
        d.qpos[self._neck_qpos] = self.wbc.neck_target  # start already looking there
        mujoco.mj_forward(m, d)
        self.wbc.step(self.targets, int(round(self.settle_time / PHYSICS_DT)))
        # its own stream, spawned from the sensors' seed: the other draws stay as they were
        self.odometry = LegOdometry(np.random.default_rng(self._sensor_rng.bit_generator.seed_seq.spawn(1)[0]))
        self.odometry.reset(*self._odometry_reading())

    def _look_up_ids(self) -> None:
        """Addresses and ids of the model elements read during an episode, looked up once per compiled
        scene (a name lookup costs more than the read; nothing is looked up by name in ``step``)."""
        m = self.model
        self._body_qpos = np.array([m.joint(j).qposadr[0] for j in C.BODY_JOINTS])
        self._body_qvel = np.array([m.joint(j).dofadr[0] for j in C.BODY_JOINTS])
        legs = {f"{s}_{j}" for s in C.SIDES for j in C.LEG_JOINTS}
        self._upper_qpos = np.array([m.joint(j).qposadr[0] for j in C.BODY_JOINTS if j not in legs])
        self._neck_qpos = np.array([m.joint(j).qposadr[0] for j in C.NECK_JOINTS])
        self._chain_idx = np.array([C.BODY_JOINTS.index(j) for j in C.CHAIN_JOINTS])
        self._chain_ranges = m.jnt_range[[m.joint(j).id for j in C.CHAIN_JOINTS]].copy()
        self._pelvis = m.body(C.BASE_BODY).id
        self._torso = m.body(C.TORSO_BODY).id
        self._free_qpos, self._free_qvel = int(m.joint(C.FREE_JOINT).qposadr[0]), int(m.joint(C.FREE_JOINT).dofadr[0])
        self._tcp_site = m.site(C.CHAIN_TIP).id
        self._sole_sites = [m.site(s).id for s in C.SOLE_SITES]
        #: qpos of the ``stand`` keyframe (nq,)
        self.stand_qpos = m.key_qpos[m.key(C.KEYFRAME).id].copy()

    def _hold(self) -> None:
        """Puts the robot down where it stands: the controller holds the current CoM, pelvis orientation
        and hand pose with the stand posture in the null space, the hand opens, the head looks at
        :meth:`gaze_point`; the CoM held is the episode's quiet-standing CoM from now on."""
        targets = self.wbc.hold_targets()
        targets.posture = self.episode.stand_posture.copy()
        self._apply_command(Command(targets, grip={"r": 0.0}, gaze=self.gaze_point()))
        self.episode.com0 = targets.com.copy()

    def _place_robot(self, base_se2: np.ndarray) -> None:
        """Moves the robot's free joint so that the ``stand`` pelvis pose is at ``base_se2``."""
        m, d = self.model, self.data
        adr, stand = self._free_qpos, self.stand_qpos
        local = np.eye(4)
        local[:3, 3] = stand[adr : adr + 3]
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, stand[adr + 3 : adr + 7])
        local[:3, :3] = rot.reshape(3, 3)
        local[:2, 3] = 0.0  # the base pose is the pelvis pose (the feet stand 2.7 cm ahead of it)
        world = se2_to_matrix(*base_se2) @ local
        d.qpos[adr : adr + 3] = world[:3, 3]
        d.qpos[adr + 3 : adr + 7] = quat_wxyz(world[:3, :3])
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)

    def _odometry_reading(self) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray], np.ndarray]:
        """What the leg odometry reads: the pelvis pose (its IMU's roll and pitch), the soles' poses
        (right, left; used relative to the pelvis: the joint kinematics) and their normal forces [N]."""
        right, left = (pose_matrix(self.data.site_xmat[s], self.data.site_xpos[s]) for s in self._sole_sites)
        return self.readout.pelvis_pose(), (right, left), self.wbc.sole_forces()

    def base_se2(self) -> np.ndarray:
        """Current pelvis pose (x, y, yaw) in world."""
        return matrix_to_se2(pose_matrix(self.data.xmat[self._pelvis], self.data.xpos[self._pelvis]))

    def table_info(self) -> TableSemantics | None:
        """The table's stored semantic information in world (what the paper stores offline): ``name``,
        ``frame`` (4, 4), ``marker`` (4, 4) AprilTag pose, ``height`` [m], ``base_candidates`` (M, 3)
        pelvis poses (x, y, yaw), ``top_shape``, ``top_size``; None without a table."""
        sc = self.episode.scene
        if sc.table is None:
            return None
        return TableSemantics(name=sc.table.name, frame=sc.table_frame.copy(), marker=sc.marker_world.copy(),
                              height=sc.table_height, base_candidates=sc.base_candidates_world(),
                              top_shape=sc.table.top_shape, top_size=sc.table.top_size)

    # --- step -----------------------------------------------------------------------------------
    def step(self, action: Any):
        if self.data is None:
            raise RuntimeError("call reset() before step()")
        self.before_step(self._command(action))
        self._substeps()
        while self.locomotion is not None and self.locomotion.holds_step and self._fall() is None:
            self._substeps()  # a walk as one macro step: the env step lasts until the walk ends
        if self.locomotion is not None and self.locomotion.relocated:
            self._camera_obs = None  # moved, or a walk ended: the next observation shows the new view
        self.episode.steps += 1
        self._evaluation = self._evaluate()
        reward, terms = self._reward(action)
        self._fall_check = None
        termination = self._termination()
        # a fall (or a subclass's failure) ends the episode unsuccessful whatever the step's evaluation
        success = bool(self._evaluation["success"]) and termination in (None, "success")
        info = {"reward_terms": terms, "is_success": success, "termination": termination,
                **{k: v for k, v in self._evaluation.items() if k != "success"}}
        if self._fall_check is not None:
            info["fall_check"] = self._fall_check
        if termination is not None and self.locomotion is not None:
            info.update(self.locomotion.info())  # a walk that the fall ended reports it (status fell)
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), reward, termination is not None, False, info

    def _substeps(self) -> None:
        """The physics substeps of one env step, the controller (and the locomotion layer) in the loop."""
        for k in range(self.frame_skip):
            self._before_substep(k)
            if self.locomotion is not None:
                self.locomotion.before_substep(self)
            self.wbc.apply(self.targets)
            mujoco.mj_step(self.model, self.data)
        self.odometry.update(*self._odometry_reading())

    def _termination(self) -> str | None:
        """Why the episode ends (a fall), or None. A walk under way ends as ``"fell"`` and the
        episode as ``FALL_WHILE_WALKING``; the check that fired is kept for ``info["fall_check"]``."""
        reason = self._fall()
        self._fall_check = reason
        if reason is not None and self.locomotion is not None and self.locomotion.fell():
            return FALL_WHILE_WALKING
        return reason

    def _fall(self) -> str | None:
        """Which fall check fires, or None: the pelvis below ``fall_height``, a robot geom other than
        the soles on the floor, the torso tilted beyond ``FALL_TILT``, or the CoM farther than
        ``FALL_COM_OUTSIDE`` outside the soles' support polygon."""
        d = self.data
        if d.xpos[self._pelvis][2] < self.fall_height:
            return "fall_pelvis_height"
        geoms = d.contact.geom[: d.ncon]
        on_floor = geoms[(geoms == self.floor_geom).any(axis=1)]
        if self._fall_geom[on_floor].any():
            return "fall_body_contact"
        if d.xmat[self._torso][8] < np.cos(FALL_TILT):  # the torso's z axis against the world's
            return "fall_torso_tilt"
        polygon = support_polygon(d.site_xpos[self.wbc.corner_sites.ravel(), :2])
        if support_margin(d.subtree_com[self._pelvis][:2], polygon) < -FALL_COM_OUTSIDE:
            return "fall_com_outside_support"
        return None

    # --- the action path: action -> one command -> applied in one place ---------------------------
    def _command(self, action: Any) -> Command:
        """The action as one :class:`Command` (validated; reads the state and changes nothing)."""
        if self.action_mode == "wbc_setpoint":
            return self._setpoint_command(self._validated_setpoint(action))
        return self._hand_delta_command(self._validated_box_action(action))

    def before_step(self, command: Command) -> None:
        """Applies one command, once per env step before the physics substeps (dm_control's
        ``Task.before_step``): body targets to the controller, grip and gaze to the servos, and the
        base goal to the locomotion layer (which may move the robot and put it down, see
        :mod:`toro_envs.locomotion`). Per-substep work stays in ``_before_substep``."""
        self._apply_command(command)
        if self.locomotion is not None:
            before = self.readout.pelvis_pose()
            self.locomotion.before_step(self, command.base_goal)
            if self.locomotion.relocated:  # moved within before_step: a put-down without steps
                self.odometry.moved(before, command.base_goal, *self._odometry_reading(),
                                    landing_xy=getattr(self.locomotion, "positioning_error", 0.0) / 2,
                                    landing_yaw=getattr(self.locomotion, "yaw_error", 0.0))
        elif command.base_goal is not None:
            raise ValueError(f"{type(self).__name__} has no locomotion layer; a command's base_goal must be None")

    def _apply_command(self, command: Command) -> None:
        """The one place where targets, grip and gaze reach the controller and the servos."""
        self.targets = command.targets
        self.wbc.set_grip(command.grip)
        if command.gaze is not None:
            self.wbc.look_at(command.gaze)

    def _validated_box_action(self, action: Any) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("action contains NaN or inf")
        return np.clip(a, -1.0, 1.0)

    def _hand_delta_command(self, a: np.ndarray) -> Command:
        """``hand_delta``: the hand target moved by the increments (leashed to the TCP, kept in the
        workspace box), grip from a[6], the rest held; no gaze (the neck holds)."""
        target = self.targets.hands[0].copy()
        tcp = self.data.site_xpos[self._tcp_site]
        pos = target[:3, 3] + a[:3] * self.hand_step
        offset = pos - tcp
        dist = np.linalg.norm(offset)
        if dist > self.target_leash:  # no wind-up far from where the hand really is
            pos = tcp + offset * (self.target_leash / dist)
        target[:3, 3] = self._clip_to_workspace(pos)
        target[:3, :3] = rotvec_to_mat(a[3:6] * self.hand_rot_step) @ target[:3, :3]
        return Command(replace(self.targets, hands=(target, *self._free_hand_targets())),
                       grip={"r": 0.5 * (a[6] + 1.0)}, base_goal=self._base_goal(a[7:]))

    def _free_hand_targets(self) -> tuple[np.ndarray, ...]:
        """The targets of the hands beyond the chain's (the free hand, :func:`toro_envs.wbc.default_config`):
        while a walk is under way the walk's (held where the hand was relative to the body), standing
        its standing anchor on the torso (:meth:`toro_envs.wbc.WholeBodyControl.free_hand_targets`)."""
        if getattr(self.locomotion, "walking", False):
            return tuple(self.targets.hands[1:])
        return self.wbc.free_hand_targets()

    def _clip_to_workspace(self, pos: np.ndarray) -> np.ndarray:
        """Keeps a hand target in ``workspace_box`` around the pelvis (pelvis yaw frame) [m]."""
        base = se2_to_matrix(*self.base_se2())
        local = base[:3, :3].T @ (pos - base[:3, 3])
        pelvis_z = self.data.xpos[self._pelvis][2] - base[2, 3]
        lo, hi = self.workspace_box + np.array([0.0, 0.0, pelvis_z])
        return base[:3, :3] @ np.clip(local, lo, hi) + base[:3, 3]

    def _validated_setpoint(self, action: Any) -> dict[str, np.ndarray]:
        if not isinstance(action, dict):
            raise ValueError(f"wbc_setpoint actions are dicts with keys {sorted(self.action_space.spaces)}")
        missing = set(self.action_space.spaces) - set(action)
        if missing:
            raise ValueError(f"wbc_setpoint action misses keys {sorted(missing)}")
        unknown = set(action) - set(self.action_space.spaces)
        if unknown:  # e.g. a relocation request to an env without a locomotion layer: never silently dropped
            raise ValueError(f"wbc_setpoint action has keys {sorted(map(str, unknown))} that {type(self).__name__} "
                             f"does not take; its keys: {sorted(self.action_space.spaces)}")
        vals = {}
        for key, space in self.action_space.spaces.items():
            v = np.asarray(action[key], dtype=np.float64)
            if v.shape != space.shape:
                raise ValueError(f"action[{key!r}] must have shape {space.shape}, got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"action[{key!r}] contains NaN or inf")
            vals[key] = v
        return vals

    def _setpoint_command(self, vals: dict[str, np.ndarray]) -> Command:
        """``wbc_setpoint``: absolute targets; grip clipped to [0, 1], posture to the joint ranges."""
        hand = np.eye(4)
        hand[:3, :3] = quat_to_mat(vals["hand_quat"])
        hand[:3, 3] = vals["hand_pos"]
        posture = self.episode.stand_posture.copy()
        lo, hi = self._chain_ranges.T
        posture[self._chain_idx] = np.clip(vals["posture"], lo, hi)
        targets = replace(self.targets, com=vals["com"].copy(), base_rot=quat_to_mat(vals["com_quat"]),
                          hands=(hand, *self._free_hand_targets()), posture=posture,
                          hand_vels=(vals["hand_vel"].copy(), *(np.zeros(6) for _ in self.targets.hands[1:])))
        return Command(targets, grip={"r": float(np.clip(vals["grip"][0], 0.0, 1.0))}, gaze=vals["gaze"],
                       base_goal=self._base_goal(vals))

    # --- observations -----------------------------------------------------------------------------
    def _proprio(self) -> np.ndarray:
        m, d, w = self.model, self.data, self.wbc
        pel, adr, vadr, tcp = self._pelvis, self._free_qpos, self._free_qvel, self._tcp_site
        rot = d.xmat[pel].reshape(3, 3)
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jp, jr, tcp)
        com = d.subtree_com[pel]
        jc = np.zeros((3, m.nv))
        mujoco.mj_jacSubtreeCom(m, d, jc, pel)
        target = self.targets.hands[0]
        return np.concatenate([
            d.qpos[self._body_qpos], d.qpos[self._neck_qpos], d.qvel[self._body_qvel],
            d.qpos[adr : adr + 3], d.qpos[adr + 3 : adr + 7], d.qvel[vadr : vadr + 3],
            rot @ d.qvel[vadr + 3 : vadr + 6],
            com, jc @ d.qvel,
            d.site_xpos[tcp], quat_wxyz(d.site_xmat[tcp].reshape(3, 3)), jp @ d.qvel,
            target[:3, 3], quat_wxyz(target[:3, :3]),
            [w.fingers["r"].level], w.contacts().astype(float),
        ])

    def _get_obs(self):
        visible = np.concatenate([self._proprio(), self._goal_obs()])
        if self.obs_mode == "state":
            return np.concatenate([visible, self._privileged_obs()])
        steps = self.episode.steps
        if self._camera_obs is None or self._frames.due(steps):
            self._camera_obs = self._render_camera_obs()
            self._frames.captured(steps)
        return {"state": visible, **{k: v.copy() for k, v in self._camera_obs.items()},
                "frame_age": np.array([self._frames.age(steps)])}

    def _render_camera_obs(self) -> dict[str, np.ndarray]:
        if self.obs_mode == "pointcloud" and self.pointcloud_rendering.sample_first:
            points, mask = self._cloud_camera().sampled_points(self.data, self.pointcloud_size, self.noise,
                                                               self._sensor_rng, min_z=FLOOR_CLEARANCE)
            return {"points": points, "mask": mask.astype(np.int8)}
        if self.obs_mode == "pointcloud":
            points, mask = self.head_pointcloud(self.pointcloud_size)
            return {"points": points, "mask": mask.astype(np.int8)}
        rgb, depth = self._head_camera().rgbd(self.data, self.noise, self._sensor_rng)
        return {"rgb": rgb, "depth": depth}

    def _head_camera(self) -> HeadCamera:
        """The head camera of this scene, made at its first use; colour images only in ``rgbd`` mode."""
        if self._camera is None:
            self._camera = HeadCamera(self.model, C.HEAD_CAMERA, color=self.obs_mode == "rgbd")
        return self._camera

    def _cloud_camera(self) -> HeadCamera:
        """The depth-only camera of the ``pointcloud`` observation when it is not the exact cloud's
        (``pointcloud_rendering``), made at its first use in a scene."""
        if self._obs_camera is None:
            r = self.pointcloud_rendering
            self._obs_camera = HeadCamera(self.model, C.HEAD_CAMERA, r.width, r.height, color=False,
                                          primitive_slices=r.primitive_slices)
        return self._obs_camera

    def head_pointcloud(self, n: int | None = None,
                        min_height: float = FLOOR_CLEARANCE) -> tuple[np.ndarray, np.ndarray]:
        """The head camera's cloud in world [m], floor removed (z > ``min_height`` [m]), from a frame
        rendered now, whatever ``camera_fps`` (on demand; the observation's frame stays as it was).

        Args:
            n: fixed size (seeded subsampling / zero padding); None: all valid points.

        Returns:
            points (n or M, 3) float32 and the validity mask (n or M,) bool.
        """
        camera = self._head_camera()
        depth = camera.depth(self.data, self.noise, self._sensor_rng)
        pts = camera.points(self.data, depth, self.noise, self._sensor_rng, min_z=min_height)
        if n is None:
            return pts.astype(np.float32), np.ones(len(pts), dtype=bool)
        return fixed_size(pts, n, self._sensor_rng)

    #: Size of :meth:`head_rgb`'s image [px]: the Xtion's RGB stream (640 x 480).
    HEAD_RGB_SIZE = (640, 480)

    def head_rgb(self) -> np.ndarray:
        """The head camera's RGB image (480, 640, 3) uint8 at the Xtion's colour resolution
        (:data:`HEAD_RGB_SIZE`), rendered now, on request (e.g. to find a table's AprilTag). Its own
        renderer, made at the first call of a scene: the observations' camera and speed stay as they are.
        Its intrinsics: :func:`toro_envs.sensors.camera_intrinsics` at this size."""
        if self._rgb_camera is None:
            self._rgb_camera = HeadCamera(self.model, C.HEAD_CAMERA, *self.HEAD_RGB_SIZE, color=True)
        return self._rgb_camera.rgb(self.data)

    # --- rendering --------------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' to make()")
            return None
        if self.render_mode == "human":
            if self._viewer is None:
                from mujoco import viewer  # imported here: it needs a display

                self._viewer = viewer.launch_passive(self.model, self.data)
            self._viewer.sync()
            return None
        if self._renderer is None:
            self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, self.width)
            self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, self.height)
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
        cam = mujoco.MjvCamera()
        base = se2_to_matrix(*self.base_se2())
        cam.lookat[:] = base[:3, 3] + base[:3, :3] @ np.array([0.3, 0.0, 0.0]) + np.array([0, 0, 0.9])
        cam.distance, cam.elevation = 2.6, -18.0
        cam.azimuth = np.degrees(self.base_se2()[2]) + 150.0
        if self.render_mode == "depth_array":
            self._renderer.enable_depth_rendering()
        else:
            self._renderer.disable_depth_rendering()
        self._renderer.update_scene(self.data, cam)
        return self._renderer.render().copy()

    def close(self) -> None:
        for r in (self._camera, self._rgb_camera, self._obs_camera, self._renderer):
            if r is not None:
                r.close()
        self._camera = self._rgb_camera = self._obs_camera = self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
