"""Test-wide settings: offscreen rendering without a display (EGL), as `make test` sets it."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
