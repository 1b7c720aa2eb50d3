"""Pictures of a map (paper Fig. 6 analogue), as PNG files: ``python -m reachability.plots``.

* capability slices: the capability index of the voxels in horizontal planes (hip and chest
  height) and in the vertical plane through the right shoulder, coloured from red (low) to blue
  (high) as in the paper's HSV scale;
* reachability with one orientation: the voxels in which a given TCP orientation (e.g. a top
  grasp) is reachable, in blue, over the grey outline of the whole workspace.

Drawn with matplotlib's Agg canvas directly (no pyplot, no global backend switch), so it works
headless and inside other programs.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from reachability.maps import CapabilityMap

#: TCP orientations of the reachability pictures (columns x, y, z = closing, -, approach).
#: Top grasp: approach straight down, closing along x.
TOP_GRASP = np.column_stack([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
#: Front grasp: approach forward (+x), closing along y (across an upright cylinder).
FRONT_GRASP = np.column_stack([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def _slice(cmap: CapabilityMap, axis: int, value: float) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """Capability on the voxel layer containing ``axis = value``: (rows, cols) image and extent."""
    grid = cmap.capability_grid()
    i = int(np.clip(np.floor((value - cmap.origin[axis]) / cmap.resolution), 0, cmap.shape[axis] - 1))
    img = np.take(grid, i, axis=axis)
    others = [a for a in range(3) if a != axis]
    lo = cmap.origin[others]
    hi = lo + np.array(cmap.shape)[others] * cmap.resolution
    return img.T, (lo[0], hi[0], lo[1], hi[1])


def capability_figure(
    cmap: CapabilityMap, heights: tuple[float, float] = (0.0, 0.30), y_plane: float = -0.26
) -> Figure:
    """Capability slices: z = each of ``heights`` and y = ``y_plane`` (base frame, [m])."""
    fig = Figure(figsize=(16, 5), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    names = "xyz"
    panels = [(2, heights[0], f"z = {heights[0]:+.2f} m (hip height)"),
              (2, heights[1], f"z = {heights[1]:+.2f} m (chest height)"),
              (1, y_plane, f"y = {y_plane:+.2f} m (right shoulder plane)")]
    im = None
    for ax, (axis, value, title) in zip(axes, panels, strict=True):
        img, ext = _slice(cmap, axis, value)
        masked = np.ma.masked_where(img <= 0, img)
        im = ax.imshow(masked, origin="lower", extent=ext, cmap="jet_r", vmin=0.0, vmax=max(0.05, float(img.max())),
                       interpolation="nearest")
        others = [names[a] for a in range(3) if a != axis]
        ax.set_xlabel(f"{others[0]} [m]")
        ax.set_ylabel(f"{others[1]} [m]")
        ax.set_title(title)
        ax.plot([0], [0], "k+", markersize=10)  # the base frame's origin
        ax.set_aspect("equal")
    fig.colorbar(im, ax=list(axes), shrink=0.8, label="capability index (red low, blue high)")
    fig.suptitle(f"Capability map of {cmap.chain.tip} in the {cmap.chain.base} frame "
                 f"({cmap.resolution * 100:.0f} cm voxels, {cmap.orientations.size} orientations)")
    return fig


def orientation_figure(
    cmap: CapabilityMap, rotation: np.ndarray, label: str, height: float = 0.0, y_plane: float = -0.26
) -> Figure:
    """Voxels reachable with the orientation bin of ``rotation`` (3, 3): 3D view and two slices.

    Args:
        cmap: the map.
        rotation: TCP orientation in the base frame, (3, 3).
        label: name of the orientation for the titles.
        height: z of the horizontal slice (base frame), [m].
        y_plane: y of the vertical slice, [m].
    """
    fig = Figure(figsize=(16, 5.5), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    ax3 = fig.add_subplot(1, 3, 1, projection="3d")
    pts = cmap.reachable_voxels(rotation)
    centers = cmap.voxel_centers().reshape(-1, 3)
    allc = centers[cmap.capability_grid().ravel() > 0]
    shell = allc[:: max(1, len(allc) // 4000)]
    ax3.scatter(*shell.T, s=2, c="0.8", alpha=0.3, depthshade=False)
    ax3.scatter(*pts.T, s=6, c="tab:blue", depthshade=True)
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.set_title(f"{len(pts)} voxels reachable with the {label} orientation")
    o = int(cmap.orientation_bins(np.asarray(rotation)[None])[0])
    hit = cmap.bits()[..., o].astype(float)
    occupied = cmap.capability_grid() > 0
    img3 = np.where(hit > 0, 2.0, np.where(occupied, 1.0, 0.0))
    for k, (axis, value, title) in enumerate(((2, height, f"slice z = {height:+.2f} m"),
                                              (1, y_plane, f"slice y = {y_plane:+.2f} m"))):
        ax = fig.add_subplot(1, 3, k + 2)
        i = int(np.clip(np.floor((value - cmap.origin[axis]) / cmap.resolution), 0, cmap.shape[axis] - 1))
        img = np.take(img3, i, axis=axis).T
        others = [a for a in range(3) if a != axis]
        lo = cmap.origin[others]
        hi = lo + np.array(cmap.shape)[others] * cmap.resolution
        rgb = np.ones((*img.shape, 3))
        rgb[img == 1.0] = (0.85, 0.85, 0.85)
        rgb[img == 2.0] = (0.12, 0.47, 0.71)
        ax.imshow(rgb, origin="lower", extent=(lo[0], hi[0], lo[1], hi[1]), interpolation="nearest")
        ax.plot([0], [0], "k+", markersize=10)
        ax.set_xlabel(f"{'xyz'[others[0]]} [m]")
        ax.set_ylabel(f"{'xyz'[others[1]]} [m]")
        ax.set_title(f"{title}: blue reachable, grey workspace")
    fig.suptitle(f"Reachability of {cmap.chain.tip} with one orientation (approach z_tcp = "
                 f"{np.round(rotation[:, 2], 2).tolist()}, closing x_tcp = {np.round(rotation[:, 0], 2).tolist()}, "
                 f"in the {cmap.chain.base} frame)")
    return fig


def write_figures(cmap: CapabilityMap, out_dir: str | Path) -> list[Path]:
    """Writes the capability slices and two orientation pictures (top, front grasp) as PNG files."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in (
        ("capability_slices.png", capability_figure(cmap)),
        ("reachable_top_grasp.png", orientation_figure(cmap, TOP_GRASP, "top-grasp")),
        ("reachable_front_grasp.png", orientation_figure(cmap, FRONT_GRASP, "front-grasp")),
    ):
        p = out / name
        fig.savefig(p)
        paths.append(p)
    return paths


def main(argv: list[str] | None = None) -> int:
    """CLI: ``python -m reachability.plots [--map PATH] --out DIR``."""
    p = argparse.ArgumentParser(prog="python -m reachability.plots", description=__doc__.splitlines()[0])
    p.add_argument("--map", type=Path, default=None, help="map file (default: the shipped TORO map)")
    p.add_argument("--out", type=Path, required=True, help="folder for the PNG files")
    args = p.parse_args(argv)
    for path in write_figures(CapabilityMap.load(args.map), args.out):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
