"""Synthetic single-view tabletop clouds: ray casting from a camera, with the Xtion noise model.

The clouds are what one depth camera sees, not samples of whole surfaces: rays of a pinhole camera
are cast (``open3d.t.geometry.RaycastingScene``) against triangle meshes of a table and objects,
then the Asus Xtion Pro Live noise of TORO_SPEC.md is applied:

- axial (along the optical axis), Nguyen, Izadi, Lovell 2012:
  ``sigma_z = 0.0012 + 0.0019 (z - 0.4)^2 + 0.0001 / sqrt(z) * theta^2 / (pi/2 - theta)^2`` [m],
  ``theta`` the angle between the ray and the surface normal;
- lateral: 0.8 px at the 640x480 focal length (577 px), so ``sigma_l = 0.8 z / 577`` [m] whatever
  the resolution that is cast;
- disparity quantisation: depth is rounded in disparity steps that are 3 mm apart at 1 m (the step
  grows with z^2);
- no return at grazing angles beyond 80 deg or outside the 0.8-3.5 m range.

Cameras follow the OpenCV convention: x right, y down, z along the optical axis. World z is up.
Objects come with their ground truth as ``Primitive``; the imperfect shapes (``ellipsoid``,
``bent_cylinder``, ``rounded_box``) carry the primitive they should be recognised as.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import open3d as o3d

from toro_envs.sensors import XTION_AXIAL_A, XTION_AXIAL_B, XTION_AXIAL_Z0, XTION_LATERAL_PX, XTION_QUANT_AT_1M
from toro_envs.spatial import rot_z

from .primitives import Primitive

SHAPES = ("sphere", "box", "cylinder", "ellipsoid", "bent_cylinder", "rounded_box")
_TRUE_KIND = {"ellipsoid": "sphere", "bent_cylinder": "cylinder", "rounded_box": "box"}


@dataclass(frozen=True)
class Camera:
    """A pinhole depth camera, defaults of the Asus Xtion Pro Live at 320x240.

    Attributes:
        pose: camera frame in world (OpenCV axes: x right, y down, z forward), (4, 4).
        width, height: image size, [px].
        fov_h, fov_v: field of view, [deg].
        near, far: valid depth range along the optical axis, [m].
    """

    pose: np.ndarray
    width: int = 320
    height: int = 240
    fov_h: float = 58.0
    fov_v: float = 45.0
    near: float = 0.8
    far: float = 3.5

    @property
    def intrinsics(self) -> np.ndarray:
        """Camera matrix K, (3, 3), [px]."""
        fx = 0.5 * self.width / np.tan(np.radians(0.5 * self.fov_h))
        fy = 0.5 * self.height / np.tan(np.radians(0.5 * self.fov_v))
        return np.array([[fx, 0.0, 0.5 * self.width], [0.0, fy, 0.5 * self.height], [0.0, 0.0, 1.0]])

    @property
    def position(self) -> np.ndarray:
        """Optical centre in world, (3,) [m]."""
        return self.pose[:3, 3].copy()


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera pose (OpenCV axes) at ``eye`` looking at ``target``, (4, 4)."""
    eye, target, up = (np.asarray(v, dtype=float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking straight along "up": any x will do
        x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, y, z])
    pose[:3, 3] = eye
    return pose


def head_camera(
    target: np.ndarray, distance: float = 1.0, pitch_deg: float = 50.0, yaw_deg: float = 0.0, **kwargs
) -> Camera:
    """A camera looking down at ``target`` from ``distance``, like TORO's head at a table.

    Args:
        target: point looked at, (3,) world [m].
        distance: range from the camera to ``target``, [m].
        pitch_deg: angle of the optical axis below the horizontal, [deg].
        yaw_deg: azimuth of the camera around ``target``; 0 puts the camera on the -x side, [deg].
        **kwargs: passed to ``Camera`` (resolution, field of view, range).
    """
    p, yw = np.radians(pitch_deg), np.radians(yaw_deg)
    back = np.array([-np.cos(p) * np.cos(yw), -np.cos(p) * np.sin(yw), np.sin(p)])
    eye = np.asarray(target, dtype=float) + distance * back
    return Camera(pose=look_at(eye, target), **kwargs)


@dataclass(frozen=True)
class XtionNoise:
    """Depth noise of the Asus Xtion Pro Live (TORO_SPEC.md). All lengths in m."""

    # The sensor's figures live in one place, toro_envs.sensors (the env's head camera uses them too).
    axial_a: float = XTION_AXIAL_A
    axial_b: float = XTION_AXIAL_B
    axial_z0: float = XTION_AXIAL_Z0
    angle_c: float = 0.0001
    lateral_px: float = XTION_LATERAL_PX
    lateral_focal_px: float = 577.0
    quant_step_1m: float = XTION_QUANT_AT_1M
    max_angle_deg: float = 80.0

    def axial_sigma(self, z: np.ndarray, theta: np.ndarray | float = 0.0) -> np.ndarray:
        """Axial standard deviation at depth z [m] and incidence angle theta [rad], [m]."""
        z = np.asarray(z, dtype=float)
        theta = np.minimum(np.asarray(theta, dtype=float), np.radians(self.max_angle_deg))
        ang = self.angle_c / np.sqrt(z) * theta**2 / (0.5 * np.pi - theta) ** 2
        return self.axial_a + self.axial_b * (z - self.axial_z0) ** 2 + ang

    def lateral_sigma(self, z: np.ndarray) -> np.ndarray:
        """Lateral standard deviation at depth z [m], [m]."""
        return self.lateral_px * np.asarray(z, dtype=float) / self.lateral_focal_px

    def quantize(self, z: np.ndarray) -> np.ndarray:
        """Round depth to the disparity steps of the sensor, [m]."""
        # disparity units c / z with c chosen so one unit is quant_step_1m deep at 1 m
        c = 1.0 / self.quant_step_1m
        return c / np.round(c / z)


@dataclass(eq=False)
class SyntheticObject:
    """An object to place in a synthetic scene.

    Attributes:
        shape: one of ``SHAPES``.
        pose: object frame in world, (4, 4) (centre of the shape; cylinder axis along z).
        size: like ``Primitive.size`` of the primitive it stands for, [m].
        deform: imperfection: ellipsoid relative semi-axes (3,); bent cylinder sagitta of the
            axis [m] (1,); rounded box edge radius [m] (1,). Empty for perfect shapes.
    """

    shape: str
    pose: np.ndarray
    size: np.ndarray
    deform: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def kind(self) -> str:
        """The primitive kind it should be recognised as."""
        return _TRUE_KIND.get(self.shape, self.shape)

    def truth(self) -> Primitive:
        """The ideal primitive of this object (nominal size, before deformation)."""
        return Primitive(self.kind, self.pose, self.size)

    def mesh(self) -> o3d.geometry.TriangleMesh:
        """Triangle mesh in world, fine enough that faceting stays below 0.1 mm."""
        s = np.asarray(self.size, dtype=float)
        if self.shape in ("sphere", "ellipsoid"):
            m = o3d.geometry.TriangleMesh.create_sphere(radius=1.0, resolution=48)
            scale = np.full(3, s[0])
            if self.shape == "ellipsoid":
                scale = scale * self.deform
            v = np.asarray(m.vertices) * scale
        elif self.shape == "box":
            m = o3d.geometry.TriangleMesh.create_box(*s)
            v = np.asarray(m.vertices) - 0.5 * s
        elif self.shape == "rounded_box":
            # Minkowski sum of a smaller box and a sphere: each unit-sphere vertex moves to the
            # corner of the inner box in its octant, which rounds every edge with radius rr.
            rr = float(self.deform[0])
            m = o3d.geometry.TriangleMesh.create_sphere(radius=1.0, resolution=48)
            n = np.asarray(m.vertices)
            v = np.sign(n) * (0.5 * s - rr) + rr * n
        elif self.shape in ("cylinder", "bent_cylinder"):
            m = o3d.geometry.TriangleMesh.create_cylinder(radius=s[0], height=s[1], resolution=96, split=24)
            v = np.asarray(m.vertices).copy()
            if self.shape == "bent_cylinder":
                # parabolic bend of the axis in the y-z plane, sagitta deform[0] at mid-height; y
                # stays horizontal for upright and lying cylinders, so the bend never enters the table
                v[:, 1] += self.deform[0] * (1.0 - (2.0 * v[:, 2] / s[1]) ** 2)
        else:
            raise ValueError(f"SyntheticObject.shape: unknown shape {self.shape!r}; allowed: {list(SHAPES)}")
        m.vertices = o3d.utility.Vector3dVector(v @ self.pose[:3, :3].T + self.pose[:3, 3])
        return m


def _pose(center: np.ndarray, yaw: float = 0.0, lying: bool = False) -> np.ndarray:
    rz = rot_z(yaw)
    pose = np.eye(4)
    # lying: the shape's z (cylinder axis) goes along the world x before the yaw
    pose[:3, :3] = rz @ (
        np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]) if lying else np.eye(3)
    )
    pose[:3, 3] = center
    return pose


def on_table(
    shape: str,
    size: np.ndarray,
    xy: np.ndarray,
    table_z: float,
    yaw: float = 0.0,
    lying: bool = False,
    deform: np.ndarray | None = None,
    base: float | None = None,
) -> SyntheticObject:
    """An object resting on a horizontal surface.

    Args:
        shape: one of ``SHAPES``.
        size: nominal size like ``Primitive.size``, [m].
        xy: position of the centre on the surface, (2,) world [m].
        table_z: height of the table top, [m].
        yaw: rotation about world z, [rad].
        lying: cylinders only: axis horizontal instead of upright.
        deform: see ``SyntheticObject.deform``.
        base: height the object rests on if not the table (stacking), [m].

    Returns:
        the object.
    """
    size = np.asarray(size, dtype=float)
    z0 = table_z if base is None else base
    deform = np.zeros(0) if deform is None else np.asarray(deform, dtype=float)
    kind = _TRUE_KIND.get(shape, shape)
    if kind == "sphere":
        half = size[0] * (deform[2] if shape == "ellipsoid" else 1.0)
    elif kind == "box":
        half = 0.5 * size[2]
    else:
        half = size[0] if lying else 0.5 * size[1]
    return SyntheticObject(shape, _pose(np.array([xy[0], xy[1], z0 + half]), yaw, lying), size, deform)


@dataclass(eq=False)
class SyntheticScene:
    """A rendered scene.

    Attributes:
        points: valid points in world, (N, 3) [m].
        labels: source of each point: -1 the table, i the i-th object, (N,).
        organized: the cloud as an image, NaN where there is no return, (H, W, 3) [m].
        camera: the camera.
        objects: the objects.
        table_z: height of the table top, [m].
    """

    points: np.ndarray
    labels: np.ndarray
    organized: np.ndarray
    camera: Camera
    objects: list[SyntheticObject]
    table_z: float


def render(
    camera: Camera,
    meshes: list[o3d.geometry.TriangleMesh],
    rng: np.random.Generator | None,
    noise: XtionNoise | None = XtionNoise(),
) -> tuple[np.ndarray, np.ndarray]:
    """Cast one ray per pixel and return the noisy hits.

    Args:
        camera: the camera.
        meshes: triangle meshes in world.
        rng: random generator for the noise (None: no noise).
        noise: the noise model (None: exact depths, only the range limits apply).

    Returns:
        organized points (H, W, 3) world [m], NaN without a return, and the index of the mesh hit
        (H, W), -1 without a return.
    """
    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(m))
    k = camera.intrinsics
    u, v = np.meshgrid(np.arange(camera.width) + 0.5, np.arange(camera.height) + 0.5)
    ray_c = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], axis=-1)
    rot, eye = camera.pose[:3, :3], camera.pose[:3, 3]
    dirs = ray_c.reshape(-1, 3) @ rot.T  # not normalised: t_hit is then the depth z
    rays = np.hstack([np.broadcast_to(eye, dirs.shape), dirs]).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    t = hit["t_hit"].numpy().astype(float)
    gid = hit["geometry_ids"].numpy().astype(np.int64)
    normals = hit["primitive_normals"].numpy().astype(float)
    ok = np.isfinite(t)
    gid = np.where(ok, gid, -1)
    z = np.where(ok, t, np.nan)
    ray_c = ray_c.reshape(-1, 3)
    if noise is not None and rng is not None:
        cos_t = np.abs(np.sum(normals * dirs, axis=1)) / np.linalg.norm(dirs, axis=1)
        theta = np.arccos(np.clip(cos_t, 0.0, 1.0))
        ok &= theta < np.radians(noise.max_angle_deg)
        zs = np.where(ok, z, 1.0)
        sl = noise.lateral_sigma(zs) / zs  # lateral noise in normalised image coordinates
        ray_c = ray_c + np.column_stack(
            [rng.normal(size=len(zs)) * sl, rng.normal(size=len(zs)) * sl, np.zeros(len(zs))]
        )
        zs = noise.quantize(zs + rng.normal(size=len(zs)) * noise.axial_sigma(zs, theta))
        z = np.where(ok, zs, np.nan)
    ok &= (z >= camera.near) & (z <= camera.far)
    pts = (ray_c * z[:, None]) @ rot.T + eye
    pts[~ok] = np.nan
    gid[~ok] = -1
    return pts.reshape(camera.height, camera.width, 3), gid.reshape(camera.height, camera.width)


def table_mesh(
    table_z: float,
    size: tuple[float, float] = (1.2, 0.8),
    center_xy: tuple[float, float] = (0.0, 0.0),
    thickness: float = 0.04,
) -> o3d.geometry.TriangleMesh:
    """A table top as a box whose upper face is at ``table_z``."""
    m = o3d.geometry.TriangleMesh.create_box(size[0], size[1], thickness)
    m.translate([center_xy[0] - 0.5 * size[0], center_xy[1] - 0.5 * size[1], table_z - thickness])
    return m


def make_scene(
    objects: list[SyntheticObject],
    rng: np.random.Generator | int | None = 0,
    camera: Camera | None = None,
    table_z: float = 0.75,
    table_size: tuple[float, float] | None = (1.2, 0.8),
    noise: XtionNoise | None = XtionNoise(),
) -> SyntheticScene:
    """Render a tabletop scene.

    Args:
        objects: the objects (see ``on_table``).
        rng: generator or seed of the noise; None renders without noise.
        camera: the camera; default ``head_camera`` 1 m from the table centre at 50 deg pitch.
        table_z: height of the table top, [m].
        table_size: table top size (x, y) [m], centred at the origin; None for no table.
        noise: noise model; None for exact depths.

    Returns:
        the scene.
    """
    if not isinstance(rng, np.random.Generator) and rng is not None:
        rng = np.random.default_rng(rng)
    if camera is None:
        camera = head_camera(np.array([0.0, 0.0, table_z]))
    meshes = [o.mesh() for o in objects]
    if table_size is not None:
        meshes.append(table_mesh(table_z, table_size))
    organized, gid = render(camera, meshes, rng, None if rng is None else noise)
    gid = np.where(gid == len(objects), -1, gid)  # the table was added last
    valid = np.isfinite(organized[..., 0])
    return SyntheticScene(
        points=organized[valid],
        labels=gid[valid],
        organized=organized,
        camera=camera,
        objects=list(objects),
        table_z=table_z,
    )


def random_object(rng: np.random.Generator, shape: str, xy: np.ndarray, table_z: float) -> SyntheticObject:
    """A graspable object of the given shape with random size, yaw and imperfection.

    Sizes: sphere radius 3-6 cm; box extents 4-14 cm (height 4-15 cm); cylinder radius 2.5-5 cm,
    height 6-20 cm, upright or lying; ellipsoid semi-axes within 8 % of the nominal radius (the
    nominal radius is their mean); bent cylinder sagitta 2-4 mm; rounded box edge radius 3-6 mm.
    """
    yaw = rng.uniform(0.0, np.pi)
    if shape in ("sphere", "ellipsoid"):
        r = rng.uniform(0.03, 0.06)
        deform = None
        if shape == "ellipsoid":
            rel = 1.0 + rng.uniform(-0.08, 0.08, size=3)
            deform = rel / rel.mean()
        return on_table(shape, [r], xy, table_z, yaw, deform=deform)
    if shape in ("box", "rounded_box"):
        ext = np.array([rng.uniform(0.04, 0.14), rng.uniform(0.04, 0.14), rng.uniform(0.04, 0.15)])
        ext[:2] = np.sort(ext[:2])[::-1]
        deform = [rng.uniform(0.003, 0.006)] if shape == "rounded_box" else None
        return on_table(shape, ext, xy, table_z, yaw, deform=deform)
    lying = bool(rng.uniform() < 0.5)
    size = [rng.uniform(0.025, 0.05), rng.uniform(0.06, 0.20)]
    deform = [rng.uniform(0.002, 0.004)] if shape == "bent_cylinder" else None
    return on_table(shape, size, xy, table_z, yaw, lying=lying, deform=deform)
