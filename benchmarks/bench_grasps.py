"""Speed of parametric grasp synthesis, and the pictures of the hand frame and of the grasps.

Times ``expert.grasps.plan_grasps`` for 200 grasps (``count=200``) on a sphere, a cylinder and a
box resting on a table (the paper, Sec. III-B: about 10 ms for 200 grasps; our goal: <= 1 ms),
and for the default spacing. Prints a table and writes JSON. Also draws:

- ``docs/hand_frame.png``: the TCP frame of the i-limb hand on a primitive (the convention of
  ``expert.grasps``), a side-view schematic and a 3D view;
- ``benchmarks/results/grasps_fig5.png``: hand frames of the generated grasps on each primitive,
  like the paper's Fig. 5.

Usage::

    python benchmarks/bench_grasps.py [--out benchmarks/results/grasps.json] [--repeats 2000]
                                      [--no-figures]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from expert.grasps import GraspSet, HandSpec, plan_grasps  # noqa: E402
from expert.perception import Primitive  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402
from toro_envs.spatial import se2_to_matrix  # noqa: E402

PAPER_MS = 10.0
GOAL_MS = 1.0


def table_primitives() -> dict[str, Primitive]:
    """One object of each kind resting on a table top at z = 0.75 m, in front of the robot."""
    table = 0.75

    def pose(z: float, yaw: float = 0.3) -> np.ndarray:
        return se2_to_matrix(0.55, -0.15, yaw, z=z)

    return {
        "sphere": Primitive("sphere", pose(table + 0.04), np.array([0.04])),
        "cylinder": Primitive("cylinder", pose(table + 0.09), np.array([0.033, 0.18])),
        "box": Primitive("box", pose(table + 0.08), np.array([0.06, 0.09, 0.16])),
    }


def load_hand() -> tuple[HandSpec, str]:
    try:
        return HandSpec.ilimb(), "assets/toro/toro.xml"
    except (FileNotFoundError, ValueError):
        # The model's values, stated here only for a tree without the robot model.
        return HandSpec(0.11, 0.018, 0.085, 0.04, 0.19), "built-in i-limb values (model not found)"


def time_call(fn, repeats: int) -> dict[str, float]:
    """Per-call wall time statistics [ms] over ``repeats`` calls after a warm-up."""
    for _ in range(20):
        fn()
    samples = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples[i] = time.perf_counter() - t0
    samples *= 1e3
    return {
        "median_ms": float(np.median(samples)),
        "p90_ms": float(np.percentile(samples, 90)),
        "min_ms": float(samples.min()),
        "mean_ms": float(samples.mean()),
    }


def run(repeats: int) -> dict:
    hand, hand_source = load_hand()
    rows = []
    for kind, prim in table_primitives().items():
        for mode, kwargs in (("count=200", {"count": 200}), ("default spacing", {})):
            n = len(plan_grasps(prim, hand, **kwargs))
            stats = time_call(lambda prim=prim, kwargs=kwargs: plan_grasps(prim, hand, **kwargs), repeats)
            rows.append({"kind": kind, "mode": mode, "size_m": prim.size.tolist(), "grasps": n, **stats})
    return {
        "benchmark": "plan_grasps on a table-top primitive",
        "hand": hand_source,
        "repeats": repeats,
        "paper_ms_for_200": PAPER_MS,
        "goal_ms_for_200": GOAL_MS,
        "provenance": provenance(),
        "rows": rows,
    }


def print_table(result: dict) -> None:
    print(f"plan_grasps, hand from {result['hand']}, {result['repeats']} calls each")
    print(f"{'kind':<9} {'mode':<16} {'grasps':>6} {'median ms':>10} {'p90 ms':>8} {'min ms':>8}  vs goal")
    for r in result["rows"]:
        verdict = ""
        if r["mode"] == "count=200":
            verdict = "ok" if r["median_ms"] <= GOAL_MS else "SLOWER than goal"
            verdict += f" ({PAPER_MS / r['median_ms']:.0f}x faster than the paper's {PAPER_MS:.0f} ms)"
        print(
            f"{r['kind']:<9} {r['mode']:<16} {r['grasps']:>6} {r['median_ms']:>10.3f} {r['p90_ms']:>8.3f} "
            f"{r['min_ms']:>8.3f}  {verdict}"
        )


# ----------------------------------------- figures ------------------------------------------


def _surface(ax, prim: Primitive, color: str = "0.75", alpha: float = 0.25) -> None:
    rot, t = prim.pose[:3, :3], prim.pose[:3, 3]
    if prim.kind == "sphere":
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 40), np.linspace(0, np.pi, 20))
        r = prim.size[0]
        pts = np.stack([r * np.cos(u) * np.sin(v), r * np.sin(u) * np.sin(v), r * np.cos(v)], axis=-1)
        pts = pts @ rot.T + t
        ax.plot_surface(*np.moveaxis(pts, -1, 0), color=color, alpha=alpha, linewidth=0)
    elif prim.kind == "cylinder":
        r, h = prim.size
        u, z = np.meshgrid(np.linspace(0, 2 * np.pi, 40), np.linspace(-h / 2, h / 2, 2))
        pts = np.stack([r * np.cos(u), r * np.sin(u), z], axis=-1) @ rot.T + t
        ax.plot_surface(*np.moveaxis(pts, -1, 0), color=color, alpha=alpha, linewidth=0)
        for zc in (-h / 2, h / 2):
            rr, uu = np.meshgrid([0, r], np.linspace(0, 2 * np.pi, 40))
            cap = np.stack([rr * np.cos(uu), rr * np.sin(uu), np.full_like(rr, zc)], axis=-1) @ rot.T + t
            ax.plot_surface(*np.moveaxis(cap, -1, 0), color=color, alpha=alpha, linewidth=0)
    else:
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        e = prim.size / 2
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * e
        corners = corners @ rot.T + t
        faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
        ax.add_collection3d(
            Poly3DCollection([corners[f] for f in faces], facecolor=color, alpha=alpha, edgecolor="0.4")
        )


def _frames(ax, grasps: GraspSet, at: np.ndarray, length: float) -> None:
    """Draw x (red, closing), y (green), z (blue, approach) of each grasp at points ``at``."""
    for axis, color in ((0, "tab:red"), (1, "tab:green"), (2, "tab:blue")):
        d = grasps.poses[:, :3, axis] * length
        ax.quiver(*at.T, *d.T, color=color, linewidth=0.8, arrow_length_ratio=0.25)


def _equal_axes(ax, centre: np.ndarray, half: float) -> None:
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


def draw_fig5(path: Path, hand: HandSpec) -> None:
    """Hand frames of the generated grasps on each primitive (like the paper's Fig. 5)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    prims = table_primitives()
    fig = plt.figure(figsize=(13, 4.8))
    for i, (kind, prim) in enumerate(prims.items()):
        g = plan_grasps(prim, hand, count=60)
        ax = fig.add_subplot(1, 3, i + 1, projection="3d")
        _surface(ax, prim)
        palm = g.poses[:, :3, 3] - hand.tcp_depth * g.approach
        _frames(ax, g, palm, 0.025)
        regions = ", ".join(
            f"{r} {c}" for r, c in zip(*np.unique(g.regions, return_counts=True), strict=True)
        )
        ax.set_title(
            f"{kind}, size {np.round(prim.size, 3).tolist()} m\n{len(g)} grasps: {regions}", fontsize=8
        )
        _equal_axes(ax, prim.pose[:3, 3], 0.12)
        ax.view_init(elev=22, azim=-60)
    fig.suptitle(
        "Parametric grasps (count=60) for the i-limb hand on table-top primitives. Frames at the palm centre "
        f"({hand.tcp_depth * 100:.0f} cm behind the TCP): x closing (red), y (green), z approach (blue)",
        fontsize=9,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=85)
    plt.close(fig)


def draw_hand_frame(path: Path, hand: HandSpec) -> None:
    """The TCP frame convention: a side-view schematic and a 3D view on a cylinder."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, FancyArrowPatch, Rectangle

    fig = plt.figure(figsize=(12, 5.2))

    # (a) side view in the x_tcp-z_tcp plane, TCP at the origin, object of radius 0.035 m.
    ax = fig.add_subplot(1, 2, 1)
    r = 0.035
    d = hand.tcp_depth
    half_len = hand.hand_length / 2
    ax.add_patch(Circle((0, 0), r, facecolor="0.85", edgecolor="0.3"))
    ax.add_patch(Rectangle((-half_len, -d - 0.03), hand.hand_length, 0.03, facecolor="0.55", edgecolor="0.2"))
    ax.text(-0.055, -d - 0.017, "palm", ha="center", va="center", color="w", fontsize=9)
    # Thumb at the proximal end, fingers at the distal end, both curling toward +z.
    ax.plot(
        [-half_len + 0.02, -half_len + 0.02, -0.035 - 0.012],
        [-d, 0.0, 0.025],
        lw=7,
        color="0.4",
        solid_capstyle="round",
    )
    ax.plot(
        [half_len - 0.02, half_len - 0.02, 0.035 + 0.012],
        [-d, 0.02, 0.04],
        lw=7,
        color="0.4",
        solid_capstyle="round",
    )
    ax.text(-half_len + 0.005, 0.035, "thumb\n(proximal)", fontsize=9, ha="left")
    ax.text(half_len - 0.005, 0.055, "fingers\n(distal)", fontsize=9, ha="right")

    def arrow(p, q, color, label, offset=(0.004, 0.004)):
        ax.add_patch(FancyArrowPatch(p, q, arrowstyle="-|>", mutation_scale=14, color=color, lw=2))
        ax.text(
            q[0] + offset[0],
            q[1] + offset[1],
            label,
            color=color,
            fontsize=11,
            bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1},
        )

    arrow((0, 0), (0.06, 0), "tab:red", "x_tcp (closing)", (0.002, -0.012))
    arrow((0, 0), (0, 0.075), "tab:blue", "z_tcp (approach)", (-0.03, 0.006))
    ax.plot(0, 0, "o", color="k")
    ax.text(0.004, 0.006, "TCP", fontsize=9)
    ax.text(-0.012, -0.006, "⊗ y_tcp", color="tab:green", fontsize=10, ha="right")
    # Grasp point on the surface facing the palm and its outward normal n = -z_tcp.
    arrow((0, -r), (0, -r - 0.022), "tab:purple", "n = -z_tcp (outward normal)", (0.006, 0.008))
    ax.plot(0, -r, "s", color="tab:purple")
    ax.annotate("", xy=(-0.05, 0), xytext=(-0.05, -d), arrowprops={"arrowstyle": "<->", "color": "0.2"})
    ax.text(-0.052, -d / 2, f"tcp_depth\n{d:.3f} m", ha="right", va="center", fontsize=8)
    ax.annotate(
        "",
        xy=(-r, -0.055 + 0.1),
        xytext=(r, -0.055 + 0.1),
        arrowprops={"arrowstyle": "<->", "color": "tab:red"},
    )
    ax.text(
        0, 0.05, f"width <= max_opening {hand.max_opening:.2f} m", ha="center", color="tab:red", fontsize=8
    )
    ax.set_xlim(-0.11, 0.11)
    ax.set_ylim(-0.085, 0.09)
    ax.set_aspect("equal")
    ax.set_title("(a) side view, y_tcp = z_tcp x x_tcp into the page", fontsize=10)
    ax.set_xlabel("x_tcp [m]")
    ax.set_ylabel("z_tcp [m]")

    # (b) 3D: one side grasp on a standing cylinder, with a schematic palm.
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    prim = Primitive("cylinder", np.eye(4), np.array([0.035, 0.16]))
    prim.pose[:3, 3] = [0, 0, 0.08]
    g = plan_grasps(prim, hand, support_plane=np.array([0.0, 0.0, 1.0, 0.0]))
    # Show the mid-height side grasp whose palm faces the viewer (camera azimuth -35 deg).
    toward_viewer = np.array([math.cos(math.radians(-35)), math.sin(math.radians(-35)), 0.0])
    score = -(g.approach @ toward_viewer) - 10.0 * (g.regions != "side") - np.abs(g.poses[:, 2, 3] - 0.08)
    k = int(np.argmax(score))
    one = g.subset(np.array([k]))
    _surface(ax3, prim, alpha=0.3)
    pose = one.poses[0]
    x, y, z, tcp = pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3]
    palm_c = tcp - hand.tcp_depth * z
    corners = np.array(
        [
            palm_c + sx * half_len * x + sy * hand.palm_width / 2 * y
            for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))
        ]
    )
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    ax3.add_collection3d(Poly3DCollection([corners], facecolor="0.5", alpha=0.6, edgecolor="0.2"))
    ax3.text(*(palm_c - half_len * x - 0.01 * z), "thumb end", fontsize=8)
    ax3.text(*(palm_c + half_len * x - 0.01 * z), "finger end", fontsize=8)
    for vec, color, label in ((x, "tab:red", "x"), (y, "tab:green", "y"), (z, "tab:blue", "z")):
        ax3.quiver(*tcp, *(0.06 * vec), color=color, linewidth=2, arrow_length_ratio=0.2)
        ax3.text(*(tcp + 0.068 * vec), label + "_tcp", color=color, fontsize=10)
    ax3.scatter(*one.contact_points[0], color="tab:purple", s=20)
    ax3.quiver(
        *one.contact_points[0], *(-0.04 * z), color="tab:purple", linewidth=1.5, arrow_length_ratio=0.25
    )
    ax3.text(*(one.contact_points[0] - 0.05 * z), "n", color="tab:purple", fontsize=10)
    _equal_axes(ax3, np.array([0.0, 0.0, 0.08]), 0.11)
    ax3.view_init(elev=20, azim=-35)
    ax3.set_title("(b) a side grasp on a cylinder: TCP frame and palm (z_tcp = -n)", fontsize=10)

    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=85)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "grasps.json")
    parser.add_argument("--repeats", type=int, default=2000, help="timed calls per case")
    parser.add_argument("--fig5", type=Path, default=ROOT / "benchmarks" / "results" / "grasps_fig5.png")
    parser.add_argument("--hand-frame", type=Path, default=ROOT / "docs" / "hand_frame.png")
    parser.add_argument("--no-figures", action="store_true")
    args = parser.parse_args(argv)

    result = run(args.repeats)
    print_table(result)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")
    if not args.no_figures:
        hand, _ = load_hand()
        draw_fig5(args.fig5, hand)
        draw_hand_frame(args.hand_frame, hand)
        print(f"wrote {args.fig5} and {args.hand_frame}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
