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

#: Axial noise sigma_z = A + B (z - Z0)^2 [m] (Nguyen et al. 2012, TORO_SPEC.md).
XTION_AXIAL_A, XTION_AXIAL_B, XTION_AXIAL_Z0 = 0.0012, 0.0019, 0.4


def xtion_axial_sigma(z: np.ndarray) -> np.ndarray:
    """Axial depth noise of the Xtion at range z [m] -> sigma [m] (Nguyen et al. 2012)."""
    z = np.asarray(z, dtype=float)
    return XTION_AXIAL_A + XTION_AXIAL_B * (z - XTION_AXIAL_Z0) ** 2


#: Disparity quantisation: depth steps grow with z^2, about 3 mm at 1 m.
XTION_QUANT_AT_1M = 0.003
XTION_LATERAL_PX = 0.8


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


class HeadCamera:
    """Renders the ``head_rgbd`` camera and turns depth into a world-frame point cloud.

    Args:
        model: compiled model with the camera.
        camera: camera name.
        width, height: image size [px] (the Xtion's 320 x 240 mode by default).
    """

    def __init__(self, model: mujoco.MjModel, camera: str = "head_rgbd", width: int = 320, height: int = 240) -> None:
        self.model = model
        self.cam_id = model.camera(camera).id
        self.width, self.height = width, height
        self._renderer = mujoco.Renderer(model, height, width)
        # Software (Mesa) rendering spends most of its time on shadows and the floor's reflection,
        # which a depth sensor's colour stream does not need.
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        fovy = np.radians(model.cam_fovy[self.cam_id])
        self.focal = 0.5 * height / np.tan(0.5 * fovy)  # square pixels [px]
        u = np.arange(width) + 0.5 - width / 2
        v = np.arange(height) + 0.5 - height / 2
        self._u, self._v = np.meshgrid(u, v)

    def close(self) -> None:
        self._renderer.close()

    def rgb(self, data: mujoco.MjData) -> np.ndarray:
        """RGB image (H, W, 3) uint8."""
        self._renderer.disable_depth_rendering()
        self._renderer.update_scene(data, camera=self.cam_id)
        return self._renderer.render().copy()

    def depth(self, data: mujoco.MjData, noise: DepthNoise | None, rng: np.random.Generator) -> np.ndarray:
        """Depth image (H, W) float32 [m] along the optical axis; invalid pixels are 0."""
        self._renderer.enable_depth_rendering()
        self._renderer.update_scene(data, camera=self.cam_id)
        z = self._renderer.render().astype(np.float64)
        self._renderer.disable_depth_rendering()
        if noise is not None and noise.scale > 0:
            z = z + rng.normal(size=z.shape) * noise.scale * xtion_axial_sigma(z)
            if noise.quantize:
                step = XTION_QUANT_AT_1M * z**2
                z = np.round(z / step) * step
        lo, hi = (noise.min_range, noise.max_range) if noise is not None else (0.0, np.inf)
        z[(z < lo) | (z > hi) | ~np.isfinite(z)] = 0.0
        return z.astype(np.float32)

    def points(self, data: mujoco.MjData, depth: np.ndarray, noise: DepthNoise | None,
               rng: np.random.Generator) -> np.ndarray:
        """World-frame points (M, 3) [m] of the valid depth pixels."""
        valid = depth > 0
        z = depth[valid].astype(np.float64)
        u, v = self._u[valid], self._v[valid]
        if noise is not None and noise.scale > 0:  # lateral noise in pixels
            u = u + rng.normal(size=u.shape) * XTION_LATERAL_PX * noise.scale
            v = v + rng.normal(size=v.shape) * XTION_LATERAL_PX * noise.scale
        # MuJoCo cameras look along -z with x right and y up. The rotation is written out per axis:
        # a tall (M, 3) @ (3, 3) BLAS call goes multi-threaded and is ten times slower on a busy machine.
        rot = data.cam_xmat[self.cam_id].reshape(3, 3)
        x, y = u * (z / self.focal), -v * (z / self.focal)
        return (x[:, None] * rot[:, 0] - z[:, None] * rot[:, 2] + y[:, None] * rot[:, 1]
                + data.cam_xpos[self.cam_id])

    def intrinsics(self) -> np.ndarray:
        """Pinhole matrix K (3, 3) [px] of the image (principal point at the centre)."""
        return np.array([[self.focal, 0, self.width / 2], [0, self.focal, self.height / 2], [0, 0, 1]])


def fixed_size(points: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Seeded subsampling or zero-padding of (M, 3) points to (n, 3), with a validity mask (n,)."""
    m = len(points)
    out = np.zeros((n, 3), dtype=np.float32)
    mask = np.zeros(n, dtype=bool)
    if m == 0:
        return out, mask
    idx = rng.choice(m, size=n, replace=False) if m > n else np.arange(m)
    out[: len(idx)] = points[idx]
    mask[: len(idx)] = True
    return out, mask
