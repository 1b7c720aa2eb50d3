"""``make demo``: renders TORO standing in the default scene to a PNG and prints where it is.

The scripted expert (a later issue) replaces this with a short evaluation.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path


def render_stand(out: Path, width: int = 960, height: int = 720) -> Path:
    """Renders the ``stand`` keyframe beside the rectangular table with an apple-like sphere."""
    # Imported here: MuJoCo fixes its GL backend when it is first imported, and main() chooses it.
    import imageio.v3 as iio
    import mujoco

    from toro_envs.scene import SceneConfig, build_scene, place_on_table

    scene = build_scene(SceneConfig(table="rect_table"))
    apple = place_on_table("sphere", (0.04,), scene.table_frame, (-0.15, -0.2))
    scene = build_scene(SceneConfig(table="rect_table", objects=(apple,)))
    m = scene.model
    m.vis.global_.offwidth, m.vis.global_.offheight = max(width, 640), max(height, 480)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    cam = mujoco.MjvCamera()
    cam.lookat[:] = (0.35, 0.0, 0.85)
    cam.distance, cam.azimuth, cam.elevation = 2.9, 215.0, -18.0
    with mujoco.Renderer(m, height, width) as renderer:
        renderer.update_scene(d, cam)
        img = renderer.render()
    out.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(out, img)
    return out


def main() -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering without a display, unless chosen
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/demo/toro_stand.png"))
    args = ap.parse_args()
    path = render_stand(args.out)
    print(f"TORO standing in the default scene: {path.resolve()}")


if __name__ == "__main__":
    main()
