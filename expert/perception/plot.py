"""A figure like the paper's Fig. 3: the cloud, the dominant plane (red) and the fitted primitive (blue).

matplotlib is imported here only (Agg backend), so the rest of the package stays free of it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import synthetic as syn
from .scene import ParsedScene, parse_scene

TZ = 0.75


def fig3_scenes(seed: int = 3) -> list[tuple[str, syn.SyntheticScene]]:
    """The objects of Fig. 3 as synthetic stand-ins: mango, cucumber, lime; plus a rounded box."""
    objects = [
        (
            "mango-like ellipsoid",
            syn.on_table("ellipsoid", [0.045], [0.0, 0.0], TZ, yaw=0.4, deform=[1.12, 0.96, 0.92]),
        ),
        (
            "cucumber-like bent cylinder",
            syn.on_table("bent_cylinder", [0.022, 0.18], [0.0, 0.0], TZ, yaw=1.1, lying=True, deform=[0.004]),
        ),
        (
            "lime-like small ellipsoid",
            syn.on_table("ellipsoid", [0.028], [0.0, 0.0], TZ, deform=[1.05, 1.0, 0.95]),
        ),
        (
            "rounded box",
            syn.on_table("rounded_box", [0.12, 0.07, 0.05], [0.0, 0.0], TZ, yaw=0.3, deform=[0.006]),
        ),
    ]
    out = []
    for k, (name, obj) in enumerate(objects):
        cam = syn.head_camera(obj.pose[:3, 3], distance=1.0, pitch_deg=50.0, yaw_deg=20.0 * (k - 1.5))
        out.append((name, syn.make_scene([obj], rng=seed + k, camera=cam, table_z=TZ)))
    return out


def draw(ax, scene: syn.SyntheticScene, res: ParsedScene, title: str, crop: float = 0.11) -> None:
    """Draw one panel on a 3-D axis.

    Plane inliers red, the points a primitive explains blue, other points grey, the fitted
    primitive's surface light blue.
    """
    center = scene.objects[0].pose[:3, 3]
    pts = scene.points
    near = np.linalg.norm(pts[:, :2] - center[:2], axis=1) < crop
    on_plane = np.zeros(len(pts), dtype=bool)
    if res.plane is not None:
        on_plane = np.abs(res.plane.height(pts)) < 0.01
    sel = near & on_plane
    ax.scatter(*pts[sel].T, s=1.2, c="tab:red", alpha=0.5, linewidths=0)
    for prim in res.objects:
        sp, _ = prim.surface(spacing=0.004)
        ax.scatter(*sp.T, s=1.0, c="lightskyblue", alpha=0.25, linewidths=0)
    mine = np.zeros(len(pts), dtype=bool)
    for prim in res.objects:
        mine |= np.abs(prim.signed_distance(pts)) < 0.006
    ax.scatter(*pts[near & mine & ~on_plane].T, s=2.0, c="tab:blue", alpha=0.9, linewidths=0)
    ax.scatter(*pts[near & ~mine & ~on_plane].T, s=2.0, c="0.3", alpha=0.9, linewidths=0)
    # the camera's viewing direction, from the object back toward the camera
    view = scene.camera.position - center
    view = 0.1 * view / np.linalg.norm(view)
    ax.quiver(*center, *view, color="k", linewidth=1.0, arrow_length_ratio=0.2)
    ax.set_xlim(center[0] - crop, center[0] + crop)
    ax.set_ylim(center[1] - crop, center[1] + crop)
    ax.set_zlim(TZ - 0.02, TZ + 2 * crop - 0.02)
    ax.set_box_aspect((1, 1, 1))
    az = np.degrees(np.arctan2(scene.camera.position[1] - center[1], scene.camera.position[0] - center[0]))
    ax.view_init(elev=40, azim=az)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_zticks([])
    fitted = ", ".join(f"{p.kind} {np.round(1000 * p.size).astype(int).tolist()} mm" for p in res.objects)
    ax.set_title(f"{title}\n-> {fitted or res.reason}", fontsize=8)


def figure3(path: str | Path = "benchmarks/results/perception_fig3.png", seed: int = 3) -> Path:
    """Render the Fig. 3 analogue to a PNG.

    Args:
        path: output file.
        seed: noise seed of the scenes.

    Returns:
        the path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenes = fig3_scenes(seed)
    fig = plt.figure(figsize=(4.0 * len(scenes), 4.4))
    for k, (name, sc) in enumerate(scenes):
        res = parse_scene(sc.points, viewpoint=sc.camera.position)
        draw(fig.add_subplot(1, len(scenes), k + 1, projection="3d"), sc, res, name)
    fig.suptitle(
        "Primitive shape fitting on ray-cast Xtion clouds at 1 m: plane red, primitive blue, "
        "arrow toward the camera",
        fontsize=9,
        y=0.99,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
