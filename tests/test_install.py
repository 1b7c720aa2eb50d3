"""A clean, non-editable install carries the assets and loads the scene."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PROBE = """
import mujoco, toro_envs, toro_assets
from toro_envs.robot import TORO_SCENE_XML, Robot
from toro_envs.scene import SceneConfig, build_scene
assert 'site-packages' in toro_envs.__file__ or '{target}' in toro_envs.__file__, toro_envs.__file__
assert str(TORO_SCENE_XML).startswith('{target}'), TORO_SCENE_XML
r = Robot()
s = build_scene(SceneConfig(table='round_table'))
d = mujoco.MjData(s.model)
mujoco.mj_resetDataKeyframe(s.model, d, 0)
mujoco.mj_step(s.model, d)
print('ok', r.mj_model.nq, s.model.nq)
"""


def test_non_editable_install_loads_scene(tmp_path: Path) -> None:
    target = tmp_path / "site"
    # The project itself only (its dependencies are those of this venv), into a fresh folder.
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--target", str(target), str(ROOT)], check=True, cwd=tmp_path)
    assert (target / "toro_assets" / "toro" / "toro.xml").is_file()
    assert (target / "toro_assets" / "scenes" / "rect_table.yaml").is_file()
    # Run from outside the checkout with the install first on the path, so the source tree is not used.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(target)
    out = subprocess.run([sys.executable, "-c", PROBE.format(target=target)], env=env, cwd=tmp_path,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ok")
