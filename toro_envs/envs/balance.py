"""TORO/Balance-v0 and -v1: stand while random pushes hit the pelvis."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from controllers import support_margin, support_polygon
from toro_envs.command import Command
from toro_envs.envs.base import PHYSICS_DT, ToroEnv, check_number
from toro_envs.scene import SceneConfig

#: Default pelvis height above which the robot counts as upright [m] (``upright_height``).
UPRIGHT_HEIGHT = 0.9


class BalanceEnv(ToroEnv):
    """## Description
    TORO stands on the floor under the compliant whole-body balancing controller (paper Sec. V)
    while pushes of random direction and size hit its pelvis. The policy shifts the CoM target of
    the controller's CoM compliance to keep the robot up.

    ## Action space
    ``action_mode="com_offset"`` (default): Box[-1, 1]^3 float32, the CoM target offset from the
    quiet-standing CoM, scaled by ``com_range`` = (0.05, 0.05, 0.03) m; values outside [-1, 1]
    are clipped. ``"wbc_setpoint"``: the Dict of absolute targets of :class:`ToroEnv`.

    ## Observation space
    See :class:`ToroEnv` (proprioception, 91 entries; no goal, no privileged state).

    ## Rewards
    ``reward = alive + com + posture + action`` with
    * ``alive = w_alive`` while standing,
    * ``com = -w_com * d^2``, d [m] the horizontal distance of the CoM from the centre of the feet,
    * ``posture = -w_posture * |q - q_stand|^2`` over the 25 body joints [rad^2],
    * ``action = -w_action * |a|^2``.

    ## Starting state
    The ``stand`` keyframe at the origin, settled for ``settle_time`` under the controller.

    ## Episode end
    Terminated on a fall (the fall checks of :class:`ToroEnv`: the pelvis below ``fall_height`` = 0.7 m, a
    body other than the feet touching the floor, the torso tilted beyond ``FALL_TILT``, the CoM beyond
    ``FALL_COM_OUTSIDE`` outside the support polygon; ``info["termination"]`` names it); truncated after
    ``max_episode_steps`` (500 = 10 s).
    ``info["is_success"]``: upright (pelvis above ``upright_height`` = 0.9 m) with the CoM inside the
    support polygon.

    ## Arguments
    ``push_impulse`` (N s, (min, max)) = (5, 20), ``push_duration`` = 0.1 s, ``push_interval``
    (s, (min, max)) = (1.5, 3.0); reward weights ``w_alive`` = 1, ``w_com`` = 100, ``w_posture``
    = 0.1, ``w_action`` = 0.01; ``upright_height`` [m] = 0.9, the pelvis height above which the robot counts
    as upright for ``is_success``; and those of :class:`ToroEnv`.

    ## Version history
    * v1: pushes of 15-30 N s (``push_impulse``), near the controller's limit: one push of 25 / 30 / 40 N s
      makes the zero action fall in 4 / 9 / 16 of 16 episodes (``python -m train.balance_pushes``), and
      it falls in 16 of 30 v1 episodes (seeds 1000-1029). Under v0's 5-20 N s it falls in none of 20.
    * v0: first version.
      Camera observations (``pointcloud``, ``rgbd``) come at the camera's 30 Hz with ``frame_age``
      (``camera_fps``; before the first release they were rendered every step, ``camera_period``).
    """

    def __init__(self, push_impulse: tuple[float, float] = (5.0, 20.0), push_duration: float = 0.1,
                 push_interval: tuple[float, float] = (1.5, 3.0), w_alive: float = 1.0, w_com: float = 100.0,
                 w_posture: float = 0.1, w_action: float = 0.01, action_mode: str = "com_offset",
                 upright_height: float = UPRIGHT_HEIGHT, **kwargs: Any) -> None:
        if not (0 <= push_impulse[0] <= push_impulse[1]):
            raise ValueError(f"push_impulse must be (min, max) with 0 <= min <= max, got {push_impulse!r}")
        if not (0 < push_interval[0] <= push_interval[1]) or not push_duration > 0:
            raise ValueError("push_interval must be (min, max) > 0 and push_duration > 0")
        self.push_impulse, self.push_duration, self.push_interval = push_impulse, push_duration, push_interval
        for name, w in (("w_alive", w_alive), ("w_com", w_com), ("w_posture", w_posture), ("w_action", w_action)):
            check_number(name, w, "(a reward weight)", low=0.0)
        self.w_alive, self.w_com, self.w_posture, self.w_action = w_alive, w_com, w_posture, w_action
        if not (np.isfinite(upright_height) and upright_height >= 0):
            raise ValueError(f"upright_height must be a height >= 0 m, got {upright_height!r}")
        self.upright_height = float(upright_height)
        self.com_range = np.array([0.05, 0.05, 0.03])
        super().__init__(action_mode=action_mode, **kwargs)
        EzPickle.__init__(self, push_impulse=push_impulse, push_duration=push_duration, push_interval=push_interval,
                          w_alive=w_alive, w_com=w_com, w_posture=w_posture, w_action=w_action,
                          action_mode=action_mode, upright_height=upright_height, **kwargs)

    @classmethod
    def action_modes(cls) -> tuple[str, ...]:
        return ("com_offset", "wbc_setpoint")

    def _make_action_space(self) -> spaces.Space:
        if self.action_mode == "com_offset":
            return spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
        return super()._make_action_space()

    def _scene_config(self, rng: np.random.Generator) -> tuple[SceneConfig, np.ndarray]:
        return SceneConfig(table=None), np.zeros(3)

    def _reset_task(self, rng: np.random.Generator) -> None:
        self._push_force = np.zeros(3)
        self._push_left = 0
        self._next_push = self._draw_interval(rng)

    def _draw_interval(self, rng: np.random.Generator) -> int:
        return int(rng.uniform(*self.push_interval) / PHYSICS_DT)

    def _before_substep(self, k: int) -> None:
        if self._push_left > 0:
            self._push_left -= 1
            if self._push_left == 0:
                self._push_force = np.zeros(3)
                self.data.xfrc_applied[self._pelvis, :3] = self._push_force
        else:
            self._next_push -= 1
            if self._next_push <= 0:
                rng = self.np_random
                angle = rng.uniform(-np.pi, np.pi)
                force = rng.uniform(*self.push_impulse) / self.push_duration
                self._push_force = force * np.array([np.cos(angle), np.sin(angle), 0.0])
                self._push_left = int(round(self.push_duration / PHYSICS_DT))
                self._next_push = self._draw_interval(rng)
                self.data.xfrc_applied[self._pelvis, :3] = self._push_force

    def _command(self, action: Any) -> Command:
        """``com_offset``: the CoM target moved from quiet standing; everything else held."""
        if self.action_mode != "com_offset":
            return super()._command(action)
        a = self._validated_box_action(action)
        return Command(replace(self.targets, com=self.episode.com0 + a * self.com_range))

    def _support_center_and_margin(self) -> tuple[np.ndarray, float]:
        corners = self.wbc.support_corners()
        com = self.data.subtree_com[self._pelvis][:2]
        return corners.mean(axis=0), float(support_margin(com, support_polygon(corners)))

    def _evaluate(self) -> dict[str, Any]:
        centre, margin = self._support = self._support_center_and_margin()  # _reward reads it this step
        upright = self.data.xpos[self._pelvis][2] > self.upright_height
        return {"success": bool(upright and margin > 0), "support_margin": margin,
                "push_force": float(np.linalg.norm(self._push_force))}

    def _reward(self, action: Any) -> tuple[float, dict[str, float]]:
        centre, _ = self._support
        com = self.data.subtree_com[self._pelvis][:2]
        q = self.data.qpos[self._body_qpos]
        a = np.asarray(action, dtype=float) if self.action_mode == "com_offset" else np.zeros(3)
        terms = {"alive": self.w_alive, "com": -self.w_com * float(np.sum((com - centre) ** 2)),
                 "posture": -self.w_posture * float(np.sum((q - self.episode.stand_posture) ** 2)),
                 "action": -self.w_action * float(np.sum(np.clip(a, -1, 1) ** 2))}
        return sum(terms.values()), terms
