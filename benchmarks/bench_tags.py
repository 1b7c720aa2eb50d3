"""Benchmark of the tables' AprilTag: detection rate, pose error and time, the detectors side by side.

The real scenes (``rect_table``, ``round_table`` at their default height, the robot standing
beside them, the scene's light) are rendered by the robot's head camera ``head_rgbd`` at the
Xtion's RGB resolution (640 x 480, MuJoCo's fovy of that camera), the camera placed by
``toro_envs.sensors.place_camera`` at ``distance`` from the tag centre and ``angle`` off the tag's
normal, on the side of the table away from the robot (azimuth within +-60 deg), rolled by up to
+-15 deg and aimed up to half the field of view beside the tag (seeded). Each image goes to the
detectors of ``expert.perception.tags`` (``pupil``: pupil_apriltags; ``opencv``: cv2.aruco with
subpixel corner refinement; ``pupil+opencv``, the expert's: opencv only where pupil misses the tag;
all with IPPE pose), then ``locate_table`` gives the table frame in world
with the true camera pose (``TableInfo.table_from_tag`` of the detection, as ``locate_table`` does).

Measured per view and detector: found or not (and whether the tag was seen at all, before
``locate_table``'s face-up check); the located (level) table frame's position error [mm] and
rotation error [deg] against the scene's true table frame (the truth is level, so this is the
heading error); the same errors of the detector's full pose (tilt included, before
``face_up_fit``) [mm, deg]; the time
of ``locate_table`` on the image [ms] (detection and pose; one call, single thread, on a possibly
shared machine: load only ever adds time). Summaries per distance: detection rate, median / p90 /
max errors over the found views, median / p90 time.

The same views also go to pupil with the principal point at ((W - 1) / 2, (H - 1) / 2) instead of
``camera_intrinsics``' (W / 2, H / 2), to check the pixel convention of the rendered images.

A second sweep varies the printed tag's size at 4 m (the largest distance) by scaling the tag
plate's geom (its texture scales with it), to show the size the tables need.

Usage:
    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_tags.py [--views 3] [--seed 0]
        [--out benchmarks/results/tags.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from expert.perception.tags import BACKENDS, TagDetector, locate_table  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402
from toro_envs.scene import TABLES, SceneConfig, build_scene  # noqa: E402
from toro_envs.sensors import HeadCamera, camera_intrinsics, look_at, place_camera  # noqa: E402
from toro_envs.spatial import rot_z  # noqa: E402
from toro_envs.tags import BLACK_SQUARE_CELLS, WHITE_MARGIN_CELLS  # noqa: E402

WIDTH, HEIGHT = 640, 480  # the Xtion's RGB
DISTANCES = (0.8, 1.5, 2.5, 4.0)  # [m]
ANGLES = (0.0, 15.0, 30.0, 45.0, 60.0)  # off the tag's normal [deg]
SIZE_SWEEP = (0.08, 0.10, 0.12, 0.14, 0.16)  # black square [m], at the largest distance
GOAL_DISTANCE, GOAL_POS_MM, GOAL_ROT_DEG = 1.5, 10.0, 1.0
MAX_AZIMUTH, MAX_ROLL = 60.0, 15.0  # [deg]


class Rig:
    """One table scene with the head camera at 640 x 480 and both detectors."""

    def __init__(self, table: str) -> None:
        self.scene = build_scene(SceneConfig(table=table))
        self.model = m = self.scene.model
        self.data = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, self.data, m.key("stand").id)
        mujoco.mj_forward(m, self.data)
        self.camera = HeadCamera(m, width=WIDTH, height=HEIGHT)
        self.k = camera_intrinsics(m, "head_rgbd", WIDTH, HEIGHT)
        self.detectors = {b: TagDetector(b) for b in BACKENDS}
        self.tag_geom = m.geom("table_tag").id
        self.plate_size = m.geom_size[self.tag_geom].copy()

    def set_tag_size(self, size: float) -> None:
        """Scales the tag plate (and so its texture) to a black square of ``size`` [m]."""
        half = size * (BLACK_SQUARE_CELLS + 2 * WHITE_MARGIN_CELLS) / BLACK_SQUARE_CELLS / 2
        self.model.geom_size[self.tag_geom, :2] = half

    def view(self, rng: np.random.Generator, distance: float, angle: float) -> tuple[np.ndarray, np.ndarray]:
        """A seeded view of the tag: the rendered RGB image and the true camera pose."""
        tag = self.scene.marker_world[:3, 3]
        t, p = np.radians(angle), np.radians(rng.uniform(-MAX_AZIMUTH, MAX_AZIMUTH))
        eye = tag + distance * np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])
        reach = max(0.0, 0.5 * distance * np.tan(np.radians(0.5 * self.model.cam_fovy[self.camera.cam_id])) - 0.1)
        r, a = reach * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
        aim = tag + np.array([r * np.cos(a), r * np.sin(a), 0.0])
        pose = look_at(eye, aim, up=(-np.cos(p), -np.sin(p), 0.0))
        roll = np.radians(rng.uniform(-MAX_ROLL, MAX_ROLL))
        pose[:3, :3] = pose[:3, :3] @ rot_z(roll)
        place_camera(self.model, self.data, self.camera.cam_id, pose)
        return self.camera.rgb(self.data), pose

    def measure(self, rgb: np.ndarray, pose: np.ndarray, backend: str, tag_size: float,
                k: np.ndarray | None = None) -> dict:
        table = dataclasses.replace(self.scene.table, tag_size=tag_size)
        truth = self.scene.table_frame
        t0 = time.perf_counter()
        loc = locate_table(self.detectors[backend], rgb, self.k if k is None else k, pose, table)
        ms = (time.perf_counter() - t0) * 1e3
        row = {"backend": backend, "found": loc.found, "tag_found": loc.tag.found, "reason": loc.reason,
               "detect_ms": ms}
        if loc.tag.found:  # the detector's full pose, tilt included, before face_up_fit
            full = table.table_from_tag(loc.tag.pose)
            row["tag_rot_err_deg"] = _angle_deg(full, truth)
            row["tag_pos_err_mm"] = float(np.linalg.norm(full[:3, 3] - truth[:3, 3]) * 1e3)
        if loc.found:
            row["pos_err_mm"] = float(np.linalg.norm(loc.pose[:3, 3] - truth[:3, 3]) * 1e3)
            row["rot_err_deg"] = _angle_deg(loc.pose, truth)
        return row

    def close(self) -> None:
        self.camera.close()


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    rel = a[:3, :3].T @ b[:3, :3]
    return float(np.degrees(np.arccos(np.clip((np.trace(rel) - 1) / 2, -1.0, 1.0))))


def run(views: int, seed: int) -> tuple[list[dict], list[dict], list[dict]]:
    """Rows of the main sweep, of the principal-point check (pupil) and of the size sweep."""
    rng = np.random.default_rng(seed)
    main_rows, pp_rows, size_rows = [], [], []
    for table in TABLES:
        rig = Rig(table)
        size = rig.scene.table.tag_size
        for distance in DISTANCES:
            for angle in ANGLES:
                for _ in range(views):
                    rgb, pose = rig.view(rng, distance, angle)
                    for backend in BACKENDS:
                        main_rows.append({"table": table, "distance": distance, "angle": angle, "tag_size": size,
                                          **rig.measure(rgb, pose, backend, size)})
                    # the other pixel convention for the principal point, (W - 1) / 2, (H - 1) / 2
                    k = rig.k.copy()
                    k[:2, 2] -= 0.5
                    pp_rows.append({"table": table, "distance": distance, "angle": angle, "tag_size": size,
                                    **rig.measure(rgb, pose, "pupil", size, k)})
        if table == TABLES[0]:
            for s in SIZE_SWEEP:
                rig.set_tag_size(s)
                for angle in ANGLES:
                    for _ in range(views):
                        rgb, pose = rig.view(rng, DISTANCES[-1], angle)
                        for backend in BACKENDS:
                            size_rows.append({"table": table, "distance": DISTANCES[-1], "angle": angle,
                                              "tag_size": s, **rig.measure(rgb, pose, backend, s)})
        rig.close()
    return main_rows, pp_rows, size_rows


def _stats(values: list[float]) -> dict:
    if not values:
        return {"median": None, "p90": None, "max": None}
    v = np.asarray(values)
    return {"median": float(np.median(v)), "p90": float(np.percentile(v, 90)), "max": float(v.max())}


def summarize(rows: list[dict], key: str) -> list[dict]:
    out = []
    for backend in BACKENDS:
        for value in sorted({r[key] for r in rows}):
            sel = [r for r in rows if r["backend"] == backend and r[key] == value]
            found = [r for r in sel if r["found"]]
            tags = [r for r in sel if r["tag_found"]]
            out.append({"backend": backend, key: value, "views": len(sel), "found": len(found),
                        "rate": len(found) / len(sel), "tag_found": len(tags),
                        "pos_err_mm": _stats([r["pos_err_mm"] for r in found]),
                        "rot_err_deg": _stats([r["rot_err_deg"] for r in found]),
                        "tag_rot_err_deg": _stats([r["tag_rot_err_deg"] for r in tags]),
                        "tag_pos_err_mm": _stats([r["tag_pos_err_mm"] for r in tags]),
                        "detect_ms": _stats([r["detect_ms"] for r in sel])})
    return out


def _fmt(x: float | None, spec: str = ".2f") -> str:
    return "-" if x is None else format(x, spec)


def print_table(summary: list[dict], key: str, unit: str) -> None:
    print(f"| detector | {key} [{unit}] | found (tag seen) | position error median / p90 / max [mm] | "
          "heading error median / p90 / max [deg] | full pose: position median / max [mm], rotation "
          "median / p90 [deg] | time median / p90 [ms] |")
    print("|---|---|---|---|---|---|---|")
    for s in summary:
        p, r, g, t = s["pos_err_mm"], s["rot_err_deg"], s["tag_rot_err_deg"], s["detect_ms"]
        q = s["tag_pos_err_mm"]
        print(f"| {s['backend']} | {s[key]} | {s['found']}/{s['views']} ({100 * s['rate']:.0f} %) ({s['tag_found']}) | "
              f"{_fmt(p['median'])} / {_fmt(p['p90'])} / {_fmt(p['max'])} | "
              f"{_fmt(r['median'], '.3f')} / {_fmt(r['p90'], '.3f')} / {_fmt(r['max'], '.3f')} | "
              f"{_fmt(q['median'])} / {_fmt(q['max'])}, {_fmt(g['median'], '.2f')} / {_fmt(g['p90'], '.2f')} | "
              f"{_fmt(t['median'], '.1f')} / {_fmt(t['p90'], '.1f')} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--views", type=int, default=3, help="views per (table, distance, angle)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="benchmarks/results/tags.json")
    args = ap.parse_args()
    t0 = time.perf_counter()
    main_rows, pp_rows, size_rows = run(args.views, args.seed)
    by_distance = summarize(main_rows, "distance")
    goal_rows = [r for r in main_rows if r["distance"] == GOAL_DISTANCE]
    by_angle_at_goal = summarize(goal_rows, "angle")
    by_size = summarize(size_rows, "tag_size")
    print(f"Tag pose over {len(main_rows) // len(BACKENDS)} views (tables {', '.join(TABLES)}, "
          f"angles {ANGLES} deg, {WIDTH} x {HEIGHT}):")
    print_table(by_distance, "distance", "m")
    print(f"\nAt {GOAL_DISTANCE} m, by view angle (goal: <= {GOAL_POS_MM:.0f} mm and {GOAL_ROT_DEG} deg):")
    print_table(by_angle_at_goal, "angle", "deg")
    pp = [{"distance": dist, "median_pos_err_mm": {
        conv: _stats([r["pos_err_mm"] for r in rows if r["backend"] == "pupil" and r["distance"] == dist
                      and r["found"]])["median"] for conv, rows in (("w/2", main_rows), ("(w-1)/2", pp_rows))}}
          for dist in DISTANCES]
    print("\nPrincipal point (pupil, median position error [mm]): " + "; ".join(
        f"{p['distance']} m: (W/2, H/2) {_fmt(p['median_pos_err_mm']['w/2'])}, "
        f"((W-1)/2, (H-1)/2) {_fmt(p['median_pos_err_mm']['(w-1)/2'])}" for p in pp))
    print(f"\nTag size at {DISTANCES[-1]} m (black square; angles {ANGLES} deg):")
    print_table(by_size, "tag_size", "m")
    goal = {}
    for backend in BACKENDS:
        found = [r for r in goal_rows if r["backend"] == backend and r["found"]]
        goal[backend] = {"all_found": len(found) == len(goal_rows) // len(BACKENDS),
                         "max_pos_err_mm": max((r["pos_err_mm"] for r in found), default=None),
                         "max_rot_err_deg": max((r["rot_err_deg"] for r in found), default=None)}
        goal[backend]["met"] = bool(goal[backend]["all_found"] and goal[backend]["max_pos_err_mm"] <= GOAL_POS_MM
                                    and goal[backend]["max_rot_err_deg"] <= GOAL_ROT_DEG)
    print(f"\nGoal at {GOAL_DISTANCE} m: " + "; ".join(
        f"{b}: {'met' if g['met'] else 'NOT met'} (max {_fmt(g['max_pos_err_mm'])} mm, "
        f"{_fmt(g['max_rot_err_deg'], '.3f')} deg)" for b, g in goal.items()))
    res = {"config": {"views": args.views, "seed": args.seed, "width": WIDTH, "height": HEIGHT,
                      "distances_m": DISTANCES, "angles_deg": ANGLES, "size_sweep_m": SIZE_SWEEP,
                      "max_azimuth_deg": MAX_AZIMUTH, "max_roll_deg": MAX_ROLL},
           "goal": {"distance_m": GOAL_DISTANCE, "pos_mm": GOAL_POS_MM, "rot_deg": GOAL_ROT_DEG, **goal},
           "by_distance": by_distance, "by_angle_at_goal_distance": by_angle_at_goal, "by_tag_size": by_size,
           "principal_point": pp, "rows": main_rows, "pp_rows": pp_rows, "size_rows": size_rows,
           "mujoco_gl": os.environ.get("MUJOCO_GL"), "provenance": provenance(),
           "wall_s": time.perf_counter() - t0}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
