"""Where ``expert.stages.localize.tag_hidden_from`` puts the head camera at a candidate base, against
where the camera is when the robot looks for the tag there.

Runs the expert (``full`` baseline, the tag found by the expert) on episodes with relocations and,
instrumenting three of its functions by wrapping them (their results unchanged):

* at every ``tag_hidden_from`` call: the camera as the check places it (``localize.camera_at``: the
  neck turned to the predicted tag from that base) and as it sits now moved with the robot (the
  check before it looked at the gaze), their distance, and :func:`~expert.stages.localize.sight_clearance`
  with each (whether the answer would differ);
* at the first look for the tag after each relocation: the real camera in the pelvis frame, against
  the prediction for the requested base made before the move (v0 lands with a positioning error, so
  both are compared in the pelvis frame).

Prints a summary and writes JSON (the records and the summary). Default seeds: the GraspClutter-v0
seeds of ``benchmarks/results/tag_clutter_seeds.json`` with a relocation.

Usage::

    MUJOCO_GL=egl python benchmarks/tag_sight_camera.py [--env TORO/GraspClutter-v0] [--seeds 314 356 ...]
        [--out benchmarks/results/tag_sight_camera.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from expert.evaluate import EpisodeRunner  # noqa: E402
from expert.stages import localize, reposition  # noqa: E402
from toro_envs.provenance import provenance  # noqa: E402
from toro_envs.spatial import se2_to_matrix  # noqa: E402

SEEDS_FROM = ROOT / "benchmarks/results/tag_clutter_seeds.json"


class Probe:
    """The records of one run; :meth:`install` wraps the functions, :meth:`uninstall` restores them."""

    def __init__(self) -> None:
        self.calls: list[dict] = []
        self.looks: list[dict] = []
        self.seed: int | None = None
        self._requested: dict | None = None  # the last relocation request's base and predicted camera
        self._originals = (localize.tag_hidden_from, localize.look, reposition.relocate)

    def install(self) -> None:
        hidden, look, relocate = self._originals

        def tag_hidden_from(ctx, base):
            self._record_call(ctx, base)
            return hidden(ctx, base)

        def look_probe(ctx, stored):
            self._record_look(ctx)
            return look(ctx, stored)

        def relocate_probe(ctx, base):
            self._requested = {"base": np.asarray(base, float), "camera": self._in_pelvis(ctx, base)}
            return relocate(ctx, base)

        localize.tag_hidden_from, localize.look, reposition.relocate = tag_hidden_from, look_probe, relocate_probe

    def uninstall(self) -> None:
        localize.tag_hidden_from, localize.look, reposition.relocate = self._originals

    @staticmethod
    def _tag(ctx) -> np.ndarray | None:
        predicted = localize.predicted_table(ctx)
        if predicted is None:
            return None
        return (predicted["frame"] @ ctx.table_estimate.stored.marker_in_table)[:3, 3]

    def _in_pelvis(self, ctx, base) -> list[float] | None:
        """The predicted camera at ``base`` in the pelvis frame there (the robot's height and tilt now)."""
        tag = self._tag(ctx)
        if tag is None:
            return None
        r = ctx.readout
        move = se2_to_matrix(*base) @ np.linalg.inv(se2_to_matrix(*r.base_se2()))
        pelvis_there = move @ r.pelvis_pose()
        camera = localize.camera_at(ctx, base, tag)
        return (np.linalg.inv(pelvis_there) @ np.append(camera, 1.0))[:3].tolist()

    def _record_call(self, ctx, base) -> None:
        tag = self._tag(ctx)
        if tag is None or ctx.scene is None or not ctx.scene.objects:
            return
        r = ctx.readout
        move = se2_to_matrix(*base) @ np.linalg.inv(se2_to_matrix(*r.base_se2()))
        as_now = (move @ r.camera_pose())[:3, 3]
        at_look = localize.camera_at(ctx, base, tag)
        now, look = localize.sight_clearance(ctx, base, camera=as_now), localize.sight_clearance(ctx, base)
        self.calls.append({"seed": self.seed, "base": [float(v) for v in base],
                           "camera_distance": float(np.linalg.norm(as_now - at_look)),
                           "clearance_as_now": now, "clearance_at_look": look,
                           "hidden_as_now": now < localize.SIGHT_MARGIN,
                           "hidden_at_look": look < localize.SIGHT_MARGIN})

    def _record_look(self, ctx) -> None:
        req, self._requested = self._requested, None  # only the first look after a relocation
        if req is None or req["camera"] is None or ctx.info.get("relocation") != "done":
            return
        r = ctx.readout
        real = (np.linalg.inv(r.pelvis_pose()) @ r.camera_pose())[:3, 3]
        self.looks.append({"seed": self.seed, "base": req["base"].tolist(), "real": real.tolist(),
                           "predicted": req["camera"],
                           "error": float(np.linalg.norm(real - np.asarray(req["camera"])))})


def summary(probe: Probe) -> dict:
    """Distribution of the camera distances, prediction errors and answer changes [m]."""
    dist = np.array([c["camera_distance"] for c in probe.calls])
    change = np.array([c["clearance_at_look"] - c["clearance_as_now"] for c in probe.calls])
    err = np.array([lk["error"] for lk in probe.looks])

    def stats(x: np.ndarray) -> dict:
        if not len(x):
            return {}
        return {"median": float(np.median(x)), "p90": float(np.percentile(x, 90)), "min": float(x.min()),
                "max": float(x.max())}

    flips = [c for c in probe.calls if c["hidden_as_now"] != c["hidden_at_look"]]
    return {"calls": len(probe.calls), "looks": len(probe.looks), "camera_distance": stats(dist),
            "clearance_change_abs": stats(np.abs(change)), "prediction_error": stats(err),
            "flips": [{"seed": c["seed"], "base": c["base"], "as_now": c["clearance_as_now"],
                       "at_look": c["clearance_at_look"]} for c in flips],
            "hidden_as_now": sum(c["hidden_as_now"] for c in probe.calls),
            "hidden_at_look": sum(c["hidden_at_look"] for c in probe.calls)}


def default_seeds() -> list[int]:
    return [s["seed"] for s in json.loads(SEEDS_FROM.read_text())["seeds"] if s["relocations"] > 0]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--env", default="TORO/GraspClutter-v0")
    ap.add_argument("--seeds", type=int, nargs="*", default=None)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/tag_sight_camera.json")
    args = ap.parse_args(argv)
    seeds = default_seeds() if args.seeds is None else args.seeds
    runner, probe = EpisodeRunner(args.env, {}, "full"), Probe()
    probe.install()
    try:
        for seed in seeds:
            probe.seed = seed
            row = runner(seed)
            print(f"seed {seed}: {'success' if row['success'] else row['failure']}", flush=True)
    finally:
        probe.uninstall()
        runner.close()
    out = summary(probe)
    cm = {k: {s: round(100 * v, 1) for s, v in out[k].items()} for k in
          ("camera_distance", "clearance_change_abs", "prediction_error")}
    print(f"{out['calls']} tag_hidden_from calls over {len(seeds)} seeds; {out['looks']} looks after a relocation")
    print(f"camera as it sits now vs turned to the tag [cm]: {cm['camera_distance']}")
    print(f"closest line of sight, change [cm]: {cm['clearance_change_abs']} (SIGHT_MARGIN "
          f"{100 * localize.SIGHT_MARGIN:.1f})")
    print(f"prediction vs the camera at the look [cm]: {cm['prediction_error']}")
    print(f"hidden: {out['hidden_as_now']} as now, {out['hidden_at_look']} at the look; answers that differ: "
          f"{len(out['flips'])}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"env": args.env, "seeds": seeds, "summary": out, "calls": probe.calls,
                                    "looks": probe.looks, "provenance": provenance()}, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
