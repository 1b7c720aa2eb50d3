"""The head RGB-D camera (Asus Xtion Pro Live analogue): depth -> point cloud, with its noise model.

Noise (TORO_SPEC.md; Nguyen, Izadi, Lovell 2012): axial sigma_z = 0.0012 + 0.0019 (z - 0.4)^2 m,
lateral sigma about 0.8 px; depth quantised like a disparity sensor (about 3 mm at 1 m). This module
is the one place of the noise model; the synthetic clouds of ``expert.perception`` follow the same
formula.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from toro_envs.spatial import matrix_to_se2, pose_matrix, rot_z, se2_to_matrix

#: Axial noise sigma_z = A + B (z - Z0)^2 [m] (Nguyen et al. 2012, TORO_SPEC.md).
XTION_AXIAL_A, XTION_AXIAL_B, XTION_AXIAL_Z0 = 0.0012, 0.0019, 0.4


def xtion_axial_sigma(z: np.ndarray) -> np.ndarray:
    """Axial depth noise of the Xtion at range z [m] -> sigma [m] (Nguyen et al. 2012)."""
    z = np.asarray(z, dtype=float)
    return XTION_AXIAL_A + XTION_AXIAL_B * (z - XTION_AXIAL_Z0) ** 2


#: Disparity quantisation: depth steps grow with z^2, about 3 mm at 1 m.
XTION_QUANT_AT_1M = 0.003
XTION_LATERAL_PX = 0.8
#: The Xtion's frame rate [Hz] (depth and colour streams at 320 x 240).
XTION_FPS = 30.0
#: Tolerance of the frame clock's comparison of step times with frame ticks [ticks].
TICK_TOL = 1e-9


@dataclass(frozen=True)
class CloudRendering:
    """How a fixed-size observation cloud is made from the head camera's depth frames.

    Attributes:
        width, height: depth image size [px].
        sample_first: draw the cloud's pixels before the noise and the noise for those alone
            (:meth:`HeadCamera.sampled_points`); False: every pixel's noise, then the sample
            (:meth:`HeadCamera.points` and :func:`fixed_size`).
        primitive_slices: facets around the axis of the rendered spheres, capsules and cylinders
            (MuJoCo's ``numslices``; ``numstacks`` half of it); None: the model's (28 and 16). A
            circle of radius r drawn with k facets is off by at most r (1 - cos(pi / k)): at 14,
            2.5 % of r, 1 mm on the arm's 4 cm capsules, below the Xtion's axial noise of 1.2 mm
            at 0.4 m and its 3 mm depth steps at 1 m.
    """

    width: int = 320
    height: int = 240
    sample_first: bool = False
    primitive_slices: int | None = None

    def __post_init__(self) -> None:
        if self.width < 8 or self.height < 8:
            raise ValueError(f"a cloud's depth image must be at least 8 x 8 px, got {self.width} x {self.height}")
        if self.primitive_slices is not None and self.primitive_slices < 4:
            raise ValueError(f"primitive_slices must be >= 4 (or None: the model's), got {self.primitive_slices}")


#: The observation clouds by name (the envs' ``pointcloud_rendering``): ``"exact"`` the Xtion's 320 x 240
#: mode, every pixel's noise, the model's primitives (the cloud of ``head_pointcloud``); ``"fast"`` a
#: 160 x 120 depth image, its pixels sampled before the noise, primitives with 14 facets (about 40 % of
#: the exact cloud's cost per frame, ``benchmarks/bench_envs.py``).
CLOUD_RENDERINGS = {"exact": CloudRendering(), "fast": CloudRendering(160, 120, sample_first=True, primitive_slices=14)}


@dataclass(frozen=True)
class DepthNoise:
    """Noise applied to rendered depth.

    Attributes:
        scale: multiplies every sigma (0 disables noise).
        quantize: apply the disparity quantisation.
        min_range: nearest valid depth [m]. The Xtion's nominal 0.8 m is relaxed to 0.4 m by
            default because TORO looks down at a table closer than that.
        max_range: farthest valid depth [m] (Xtion: 3.5 m).
    """

    scale: float = 1.0
    quantize: bool = True
    min_range: float = 0.4
    max_range: float = 3.5


class FrameClock:
    """When a camera with frame rate ``fps`` [Hz] delivers frames to a loop of step ``dt`` [s].

    A frame is captured at the first step at or after each tick k / fps (k = 0, 1, ...) of the
    clock, step n being at time n * dt: at 30 Hz and 20 ms steps on steps 0, 2, 4, 5, 7, 9, 10, ...
    (3 of every 5). At most one frame per step: several ticks within one step give one frame.
    ``fps`` None: no ticks; frames only where the caller captures one anyway (:meth:`captured`).
    """

    def __init__(self, fps: float | None, dt: float) -> None:
        if fps is not None and not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"a camera frame rate must be > 0 Hz (or None for no periodic frames), got {fps!r}")
        self.fps, self.dt = fps, dt
        self.reset()

    def reset(self) -> None:
        """A new episode: the next tick is at time 0; no frame yet."""
        self._next_tick = 0
        self.capture_step: int | None = None

    def due(self, step: int) -> bool:
        """Whether a frame is captured at ``step`` (a tick fell since the last capture)."""
        return self.fps is not None and step * self.dt * self.fps >= self._next_tick - TICK_TOL

    def captured(self, step: int) -> None:
        """A frame was captured at ``step``; the next one is due at the first tick after it."""
        self.capture_step = step
        if self.fps is not None:
            self._next_tick = int(np.floor(step * self.dt * self.fps + TICK_TOL)) + 1

    def age(self, step: int) -> float:
        """Time since the last capture at ``step`` [s]."""
        if self.capture_step is None:
            raise ValueError("no frame captured yet this episode; call captured() first")
        return (step - self.capture_step) * self.dt


class HeadCamera:
    """Renders the ``head_rgbd`` camera and turns depth into a world-frame point cloud.

    One MuJoCo renderer, made once and reused for every frame; one scene update per frame
    (:meth:`rgbd` renders both images from it). Its offscreen buffer is the image's size: MuJoCo
    otherwise allocates the model's ``offwidth`` x ``offheight`` (1280 x 960 in ``scene.xml``) and
    clears all of it at every frame.

    Args:
        model: compiled model with the camera.
        camera: camera name.
        width, height: image size [px] (the Xtion's 320 x 240 mode by default).
        color: whether colour images are wanted (:meth:`rgb`, :meth:`rgbd`): the buffer is
            multisampled as MuJoCo's default offscreen buffer (``offsamples``). False: depth only,
            without multisampling; the depth images are the same (the depth of a multisampled
            buffer is read from one sample), at a fraction of the rendering cost.
        primitive_slices: facets of the rendered spheres, capsules and cylinders
            (:attr:`CloudRendering.primitive_slices`); None: the model's.
    """

    def __init__(self, model: mujoco.MjModel, camera: str = "head_rgbd", width: int = 320, height: int = 240,
                 color: bool = True, primitive_slices: int | None = None) -> None:
        self.model = model
        self.cam_id = model.camera(camera).id
        self.width, self.height = width, height
        self.color = color
        self._renderer = _offscreen_renderer(model, width, height, model.vis.quality.offsamples if color else 0,
                                             primitive_slices)
        # Software (Mesa) rendering spends most of its time on shadows and the floor's reflection,
        # which a depth sensor's colour stream does not need.
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self.focal = float(camera_intrinsics(model, self.cam_id, width, height)[0, 0])  # square pixels [px]
        u = np.arange(width) + 0.5 - width / 2
        v = np.arange(height) + 0.5 - height / 2
        self._u, self._v = (a.ravel() for a in np.meshgrid(u, v))
        self._depth_buffer = np.empty((height, width), dtype=np.float32)

    def close(self) -> None:
        self._renderer.close()

    def rgb(self, data: mujoco.MjData) -> np.ndarray:
        """RGB image (H, W, 3) uint8."""
        self._update(data)
        return self._render_rgb()

    def depth(self, data: mujoco.MjData, noise: DepthNoise | None, rng: np.random.Generator) -> np.ndarray:
        """Depth image (H, W) float32 [m] along the optical axis with ``noise`` (:func:`noisy_depth`);
        invalid pixels are 0."""
        self._update(data)
        return noisy_depth(self._render_depth(), noise, rng)

    def rgbd(self, data: mujoco.MjData, noise: DepthNoise | None,
             rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """RGB (H, W, 3) uint8 and depth (as :meth:`depth`) of one frame (one scene update)."""
        self._update(data)
        depth = noisy_depth(self._render_depth(), noise, rng)
        return self._render_rgb(), depth

    def _update(self, data: mujoco.MjData) -> None:
        self._renderer.update_scene(data, camera=self.cam_id)

    def _render_depth(self) -> np.ndarray:
        self._renderer.enable_depth_rendering()
        z = self._renderer.render(out=self._depth_buffer).astype(np.float64)
        self._renderer.disable_depth_rendering()
        return z

    def _render_rgb(self) -> np.ndarray:
        if not self.color:
            raise ValueError("this HeadCamera renders depth only; make it with color=True for RGB images")
        return self._renderer.render().copy()

    def points(self, data: mujoco.MjData, depth: np.ndarray, noise: DepthNoise | None,
               rng: np.random.Generator, min_z: float = -np.inf) -> np.ndarray:
        """World-frame points (M, 3) [m] of the valid depth pixels, those at or below the world height
        ``min_z`` [m] left out (their other two coordinates are never computed)."""
        valid = depth.ravel() > 0
        z = depth.ravel()[valid].astype(np.float64)
        u, v = self._u[valid], self._v[valid]
        if noise is not None and noise.scale > 0:  # lateral noise in pixels
            u = u + rng.normal(size=u.shape) * XTION_LATERAL_PX * noise.scale
            v = v + rng.normal(size=v.shape) * XTION_LATERAL_PX * noise.scale
        rot, pos = data.cam_xmat[self.cam_id].reshape(3, 3), data.cam_xpos[self.cam_id]
        scale = z / self.focal
        x, y = u * scale, -v * scale

        def world(axis: int, keep: np.ndarray | slice) -> np.ndarray:
            return _world_axis(rot, pos, axis, x[keep], y[keep], z[keep])

        height = world(2, slice(None))
        keep = height > min_z
        return np.column_stack([world(0, keep), world(1, keep), height[keep]])

    def sampled_points(self, data: mujoco.MjData, n: int, noise: DepthNoise | None, rng: np.random.Generator,
                       min_z: float = -np.inf) -> tuple[np.ndarray, np.ndarray]:
        """A fixed-size world-frame cloud (n, 3) float32 [m] and its validity mask (n,) bool from a frame
        rendered now, its pixels sampled *before* the noise is drawn: the pixels whose noise-free depth
        is in ``noise``'s range and whose noise-free point is above the world height ``min_z`` [m] are
        the candidates; n of them are drawn with ``rng`` (all of them, zero-padded, if fewer), and only
        those get the sensor's noise (axial, quantisation and lateral, as :func:`noisy_depth` and
        :meth:`points`). Each point has the same noise distribution as in :meth:`points` followed by
        :func:`fixed_size`; which points are candidates is decided on the noise-free depth (a point that
        the noise takes out of range or below ``min_z`` stays in the cloud). The cost of a frame is the
        rendering plus work on n points instead of every pixel."""
        self._update(data)
        z = self._render_depth().ravel()
        rot, pos = data.cam_xmat[self.cam_id].reshape(3, 3), data.cam_xpos[self.cam_id]
        lo, hi = (noise.min_range, noise.max_range) if noise is not None else (0.0, np.inf)
        # The height of a pixel's point is linear in its depth: pos_z + z (u r_zx - v r_zy) / f - z r_zz.
        height = z * ((self._u * rot[2, 0] - self._v * rot[2, 1]) / self.focal - rot[2, 2]) + pos[2]
        candidates = np.flatnonzero((z > 0) & (z >= lo) & (z <= hi) & (height > min_z))
        if len(candidates) > n:
            candidates = candidates[rng.choice(len(candidates), size=n, replace=False)]
        z = _axial_noise(z[candidates], noise, rng)
        u, v = self._u[candidates], self._v[candidates]
        if noise is not None and noise.scale > 0:
            u = u + rng.normal(size=u.shape) * XTION_LATERAL_PX * noise.scale
            v = v + rng.normal(size=v.shape) * XTION_LATERAL_PX * noise.scale
        x, y = u * (z / self.focal), -v * (z / self.focal)
        out = np.zeros((n, 3), dtype=np.float32)
        mask = np.zeros(n, dtype=bool)
        out[: len(z)] = np.column_stack([_world_axis(rot, pos, axis, x, y, z) for axis in range(3)])
        mask[: len(z)] = True
        return out, mask

    def intrinsics(self) -> np.ndarray:
        """Pinhole matrix K (3, 3) [px] of the image (:func:`camera_intrinsics`)."""
        return camera_intrinsics(self.model, self.cam_id, self.width, self.height)


def camera_intrinsics(model: mujoco.MjModel, camera: int | str, width: int, height: int) -> np.ndarray:
    """Pinhole matrix K (3, 3) [px] of a MuJoCo camera rendered at ``width`` x ``height``.

    MuJoCo renders square pixels with the vertical field of view ``cam_fovy``. The principal point
    is (width / 2, height / 2) in the pixel coordinates that AprilTag detectors report: with it
    rendered tags are found closer to the truth than with ((width - 1) / 2, (height - 1) / 2)
    (median position error at 1.5 m and 640 x 480: 0.41 vs 1.87 mm, ``benchmarks/bench_tags.py``).
    """
    fovy = np.radians(model.cam_fovy[model.camera(camera).id])
    focal = 0.5 * height / np.tan(0.5 * fovy)
    return np.array([[focal, 0, width / 2], [0, focal, height / 2], [0, 0, 1]])


def camera_pose(data: mujoco.MjData, camera_id: int) -> np.ndarray:
    """A camera's frame in world (MuJoCo convention: x right, y up, looking along -z), (4, 4)."""
    return pose_matrix(data.cam_xmat[camera_id], data.cam_xpos[camera_id])


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera pose (4, 4, MuJoCo convention) at ``eye`` looking at ``target`` with the image's up
    toward ``up`` (world, (3,)).

    Raises:
        ValueError: ``eye`` equals ``target``, or the view direction is parallel to ``up``.
    """
    eye, target, up = (np.asarray(v, dtype=float) for v in (eye, target, up))
    back = eye - target
    if np.linalg.norm(back) < 1e-9:
        raise ValueError("look_at: eye and target coincide")
    z = back / np.linalg.norm(back)
    x = np.cross(up, z)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: the view direction is parallel to up; give another up vector")
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    pose[:3, 3] = eye
    return pose


def place_camera(model: mujoco.MjModel, data: mujoco.MjData, camera_id: int, pose: np.ndarray) -> None:
    """Moves a camera to the world pose ``pose`` (4, 4, MuJoCo camera convention) by changing its
    offset from its body in ``model`` (the body stays where it is), then updates ``data``'s
    kinematics. For views that the robot's own head cannot take (benchmarks, tests)."""
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise ValueError("camera pose must be a finite 4x4 matrix")
    body = model.cam_bodyid[camera_id]
    rot_b = data.xmat[body].reshape(3, 3)
    local = rot_b.T @ pose[:3, :3]
    model.cam_pos[camera_id] = rot_b.T @ (pose[:3, 3] - data.xpos[body])
    mujoco.mju_mat2Quat(model.cam_quat[camera_id], local.flatten())
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)


def noisy_depth(z: np.ndarray, noise: DepthNoise | None, rng: np.random.Generator) -> np.ndarray:
    """Rendered depth (H, W) [m] -> the sensor's depth image (H, W) float32 [m]: axial noise, disparity
    quantisation, and 0 outside the valid range (``noise``; None: exact depth, every finite depth valid)."""
    z = _axial_noise(z, noise, rng)
    lo, hi = (noise.min_range, noise.max_range) if noise is not None else (0.0, np.inf)
    z[(z < lo) | (z > hi) | ~np.isfinite(z)] = 0.0
    return z.astype(np.float32)


def _axial_noise(z: np.ndarray, noise: DepthNoise | None, rng: np.random.Generator) -> np.ndarray:
    """Rendered depths [m] (any shape) with the Xtion's axial noise and disparity quantisation (``noise``;
    None or scale 0: unchanged), float64."""
    if noise is not None and noise.scale > 0:
        z = z + rng.normal(size=z.shape) * noise.scale * xtion_axial_sigma(z)
        if noise.quantize:
            step = XTION_QUANT_AT_1M * z**2
            z = np.round(z / step) * step
    return z


def _world_axis(rot: np.ndarray, pos: np.ndarray, axis: int, x: np.ndarray, y: np.ndarray,
                z: np.ndarray) -> np.ndarray:
    """World coordinate ``axis`` of camera-frame points given by their image-plane offsets x, y and depth z
    [m] (MuJoCo cameras look along -z with x right and y up) for the camera at ``rot`` (3, 3), ``pos`` (3,).
    One pass over flat arrays per axis: a tall (M, 3) @ (3, 3) BLAS call goes multi-threaded and is ten
    times slower on a busy machine."""
    r = rot[axis]
    return x * r[0] - z * r[2] + y * r[1] + pos[axis]


def _offscreen_renderer(model: mujoco.MjModel, width: int, height: int, samples: int,
                        slices: int | None = None) -> mujoco.Renderer:
    """A renderer whose offscreen buffer is (width, height) with ``samples`` multisampling and, unless
    ``slices`` is None, primitives of ``slices`` facets (``numstacks`` half of it; MuJoCo builds them
    into the renderer's context); the model's own settings (which the env's viewer renderer reads) are
    put back."""
    vis, quality = model.vis, model.vis.quality
    saved = vis.global_.offwidth, vis.global_.offheight, quality.offsamples, quality.numslices, quality.numstacks
    vis.global_.offwidth, vis.global_.offheight, quality.offsamples = width, height, samples
    if slices is not None:
        quality.numslices, quality.numstacks = slices, max(2, slices // 2)
    try:
        return mujoco.Renderer(model, height, width)
    finally:
        (vis.global_.offwidth, vis.global_.offheight, quality.offsamples, quality.numslices,
         quality.numstacks) = saved


def fixed_size(points: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Seeded subsampling or zero-padding of (M, 3) points to (n, 3), with a validity mask (n,); rows of
    any width (M, k) -> (n, k) alike (points with their colours)."""
    m = len(points)
    out = np.zeros((n, *np.shape(points)[1:]), dtype=np.float32)
    mask = np.zeros(n, dtype=bool)
    if m == 0:
        return out, mask
    idx = rng.choice(m, size=n, replace=False) if m > n else np.arange(m)
    out[: len(idx)] = points[idx]
    mask[: len(idx)] = True
    return out, mask


#: Leg odometry's position noise per step: sigma of each planar axis as a fraction of the pelvis'
#: planar travel during the step's stance [1] (drawn at each change of the stance foot).
ODOMETRY_XY_PER_M = 0.02
#: Leg odometry's heading noise per step: sigma as a fraction of the stance's turn [1] ...
ODOMETRY_YAW_PER_RAD = 0.02
#: ... plus this much per metre of planar travel [rad/m] (the IMU's yaw drift while walking).
ODOMETRY_YAW_PER_M = 0.005
#: Draws are truncated at this many sigmas, so that the drift has a hard bound [1].
ODOMETRY_TRUNCATION = 3.0
#: Largest planar distance of the pelvis from its stance foot [m]: the lever of a heading error drawn at the foot.
ODOMETRY_LEVER = 0.3
#: The stance foot changes when it carries less than this fraction of the soles' total normal force [1].
ODOMETRY_UNLOADED = 0.2


class LegOdometry:
    """The robot's own estimate of its pelvis pose, from what a robot has: leg odometry and the IMU.

    Leg odometry: the stance foot is held where the estimate put it, and the pelvis follows from the
    joint kinematics (the stance foot's pose relative to the pelvis, which the joint angles alone
    fix); the stance foot is the sole that carries the load (the ankle force sensors,
    :meth:`toro_envs.wbc.WholeBodyControl.sole_forces`), and it changes when it carries less than
    :data:`ODOMETRY_UNLOADED` of the total: the new stance foot is then placed by the estimate. Roll
    and pitch come from the IMU (gravity makes them observable, so they do not drift); the heading
    from the legs.

    Drift model (stated, seeded): at every change of the stance foot (one per step) the new stance
    foot's planar pose gets an error drawn from a normal distribution truncated at
    :data:`ODOMETRY_TRUNCATION` sigmas, with sigma = :data:`ODOMETRY_XY_PER_M` x the pelvis' planar
    travel during the ending stance in x and y, and :data:`ODOMETRY_YAW_PER_RAD` x its turn +
    :data:`ODOMETRY_YAW_PER_M` x its travel in yaw. Standing still there is no drift. Hence a hard
    bound, :attr:`bound_xy` [m] and :attr:`bound_yaw` [rad]: the heading error is at most the sum of
    the yaw draws' bounds, and the position error at most the sum of the position draws' bounds
    (sqrt(2) x 3 sigma each) plus each yaw draw's bound times the pelvis' travel after it and
    :data:`ODOMETRY_LEVER` (the lever arms; small angles).
    A stance foot that slips is not seen by leg odometry and adds to the error beyond this bound.

    A relocation without steps (the ``relocate`` mode's put-down, :meth:`moved`) is counted as the
    motion that was asked for: a real robot does not know its landing error (that is what looking at
    the table's tag again is for), so the estimate then differs from the truth by the landing error,
    and the bounds grow by the mode's largest landing error given there.

    The estimate starts at the true pelvis pose at reset (the odometry frame is the world at reset).

    Args:
        rng: the seeded generator of the drift draws.
    """

    def __init__(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._stance: int | None = None

    def reset(self, pelvis: np.ndarray, feet: tuple[np.ndarray, np.ndarray], forces: np.ndarray) -> None:
        """Starts at the true pelvis pose ``pelvis`` (4, 4) with the feet's poses (4, 4) each
        (right, left) and their normal forces (2,) [N]."""
        self._stance = int(np.argmax(forces))
        self.pose = np.array(pelvis, dtype=float)
        self._place_stance(pelvis, feet[self._stance])
        self._since = matrix_to_se2(self.pose)  # the estimate at the last change of stance
        self._bound_xy = self.bound_yaw = 0.0
        self.steps = 0

    @property
    def bound_xy(self) -> float:
        """The most the planar position estimate can be off by now [m] (the drift model's bound)."""
        return self._bound_xy + self.bound_yaw * ODOMETRY_LEVER

    def update(self, pelvis: np.ndarray, feet: tuple[np.ndarray, np.ndarray], forces: np.ndarray) -> None:
        """One reading: the pelvis' measured pose ``pelvis`` (4, 4; only its roll and pitch are used,
        the IMU's), the feet's poses (4, 4; only relative to ``pelvis`` are they used, the joint
        kinematics) and the soles' normal forces (2,) [N]."""
        if self._stance is None:
            raise ValueError("LegOdometry.update before reset(); the env resets it with the scene")
        total = float(forces.sum())
        other = 1 - self._stance
        if total > 0 and forces[self._stance] < ODOMETRY_UNLOADED * total and forces[other] > forces[self._stance]:
            self._change_stance(pelvis, feet, other)
        self.pose = self._pelvis_from(pelvis, feet[self._stance])

    def moved(self, before: np.ndarray, goal: np.ndarray, pelvis: np.ndarray, feet: tuple[np.ndarray, np.ndarray],
              forces: np.ndarray, landing_xy: float, landing_yaw: float) -> None:
        """A relocation without steps from the pelvis pose ``before`` (4, 4, the controller's frame)
        to the goal (x, y, yaw) asked for: the estimate moves by the asked motion; then it restarts
        from the new stance (``pelvis``, ``feet``, ``forces`` as in :meth:`update`). ``landing_xy``
        [m] and ``landing_yaw`` [rad] are the largest landing errors in x and y each, and in yaw
        (added to the bounds)."""
        rel = np.linalg.inv(se2_to_matrix(*matrix_to_se2(before))) @ se2_to_matrix(*goal)
        believed = se2_to_matrix(*matrix_to_se2(se2_to_matrix(*matrix_to_se2(self.pose)) @ rel))
        believed[:3, :3] = believed[:3, :3] @ _tilt(pelvis)  # the IMU's roll and pitch
        believed[2, 3] = pelvis[2, 3]
        self._stance = int(np.argmax(forces))
        self.pose = believed
        self._place_stance(pelvis, feet[self._stance])
        self._since = matrix_to_se2(self.pose)
        self._bound_xy += np.hypot(landing_xy, landing_xy) + self.bound_yaw * float(np.hypot(*rel[:2, 3]))
        self.bound_yaw += landing_yaw

    def _place_stance(self, pelvis: np.ndarray, foot: np.ndarray) -> None:
        """The stance foot's estimated position (3,) and heading, from the estimate :attr:`pose` and the
        foot's pose relative to the pelvis (kinematics)."""
        self._foot_pos = self.pose[:3, :3] @ (pelvis[:3, :3].T @ (foot[:3, 3] - pelvis[:3, 3])) + self.pose[:3, 3]
        self._foot_yaw = matrix_to_se2(self.pose)[2] + matrix_to_se2(foot)[2] - matrix_to_se2(pelvis)[2]

    def _change_stance(self, pelvis: np.ndarray, feet: tuple[np.ndarray, np.ndarray], new: int) -> None:
        """The new stance foot placed by the estimate, with the step's drift draw."""
        self.pose = self._pelvis_from(pelvis, feet[self._stance])
        self._place_stance(pelvis, feet[new])
        now = matrix_to_se2(self.pose)
        travel = float(np.hypot(*(now[:2] - self._since[:2])))
        turn = abs(float(np.angle(np.exp(1j * (now[2] - self._since[2])))))
        sigma_xy = ODOMETRY_XY_PER_M * travel
        sigma_yaw = ODOMETRY_YAW_PER_RAD * turn + ODOMETRY_YAW_PER_M * travel
        t = ODOMETRY_TRUNCATION
        dx, dy, dyaw = np.clip(self._rng.standard_normal(3), -t, t) * (sigma_xy, sigma_xy, sigma_yaw)
        self._foot_pos = self._foot_pos + (dx, dy, 0.0)  # the error is about the foot itself
        self._foot_yaw += dyaw
        self._bound_xy += np.sqrt(2) * t * sigma_xy + self.bound_yaw * travel
        self.bound_yaw += t * sigma_yaw
        self._stance, self._since = new, now
        self.steps += 1

    def _pelvis_from(self, pelvis: np.ndarray, foot: np.ndarray) -> np.ndarray:
        """The pelvis estimate from the stance foot's estimate and the legs' kinematics: the heading
        from the foot's heading relative to the pelvis, roll and pitch from the IMU (``pelvis``' own);
        the position is the foot's minus the foot-to-pelvis vector of the kinematics turned by that
        orientation (a foot that tilts on its edge moves the pelvis estimate only by what it moves)."""
        yaw = self._foot_yaw - (matrix_to_se2(foot)[2] - matrix_to_se2(pelvis)[2])
        out = np.eye(4)
        out[:3, :3] = rot_z(yaw) @ _tilt(pelvis)
        out[:3, 3] = self._foot_pos - out[:3, :3] @ (pelvis[:3, :3].T @ (foot[:3, 3] - pelvis[:3, 3]))
        return out


def _tilt(pose: np.ndarray) -> np.ndarray:
    """The rotation of ``pose`` (4, 4) with its heading removed (its roll and pitch), (3, 3)."""
    return rot_z(-matrix_to_se2(pose)[2]) @ pose[:3, :3]
