"""``make demo``: a short evaluation of the scripted expert on the default scene, with a video.

Runs 3 seeded episodes of ``TORO/GraspReposition-v0`` (the robot starts where the object is out of
reach, repositions by Algorithm 1 and grasps) and points to the table, the plot and the video.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from expert.evaluate import main as evaluate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/demo"))
    ap.add_argument("--episodes", type=int, default=3)
    args = ap.parse_args()
    evaluate(["--env", "TORO/GraspReposition-v0", "--episodes", str(args.episodes), "--seed", "0",
              "--out", str(args.out), "--video"])
    out = args.out.resolve()
    videos = sorted(out.glob("video_*/*.mp4"))
    print(f"table:  {out / 'table.md'}")
    print(f"plot:   {out / 'success_by_kind.png'}")
    print(f"video:  {videos[0] if videos else 'none'}")
    print(f"rows:   {out / 'results.csv'}")


if __name__ == "__main__":
    main()
