"""The locomotion layer: moves TORO's base to a goal pelvis pose (DESIGN.md "Time", "Action layer").

A locomotion mode takes the base goal of the env step's :class:`toro_envs.command.Command` in the
env's ``before_step`` and reports its status in ``info``. The interface, for a move that ends within
the step (:class:`Relocate`) and for one that runs across env steps (a walk, a later version):

* ``reset(env)`` once per episode, after the scene is compiled (ids are looked up there);
* ``before_step(env, goal)`` once per env step, before the physics substeps: ``goal`` (x, y, yaw)
  [m, m, rad] in world starts a move, None continues (or holds);
* ``status``: None before the first request, then ``"running"`` (a walk under way), ``"done"``,
  ``"refused"`` (the goal is not admissible; the robot stays) or ``"fell"``;
* ``info()``: the entries the env adds to ``info``: ``locomotion`` (the mode's name),
  ``relocations`` (moves finished) and ``relocation`` (``status``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

if TYPE_CHECKING:
    from toro_envs.envs.base import ToroEnv


def draw_positioning_error(rng: np.random.Generator, positioning_error: float, yaw_error: float) -> np.ndarray:
    """One landing error of the ``relocate`` mode, (3,): x, y uniform in +/- ``positioning_error`` / 2
    [m] (a square of side ``positioning_error``, the paper's cube), yaw uniform in +/- ``yaw_error``
    [rad]."""
    return np.array([rng.uniform(-0.5, 0.5) * positioning_error, rng.uniform(-0.5, 0.5) * positioning_error,
                     rng.uniform(-1, 1) * yaw_error])


class Relocate:
    """The ``relocate`` mode: the robot is put down at the goal, without walking.

    The pelvis is moved to the goal plus a landing error (:func:`draw_positioning_error`), the
    robot stands in the ``stand`` keyframe there (the scene's objects stay where they are), and it
    settles under the balancing controller for ``settle_time`` before control returns, all within
    the env step of the request. A goal where the robot would touch anything but the floor (the
    table, the object) is refused and the robot stays.

    Args:
        positioning_error: side of the square of the landing error in x and y [m].
        yaw_error: largest landing error in yaw [rad].
        settle_time: simulated time the robot settles after landing [s].
        cooldown: env steps after a request during which :attr:`ready` is False (the ``hand_delta``
            action ignores requests then; ``wbc_setpoint`` requests are always executed).
    """

    name = "relocate"

    def __init__(self, positioning_error: float = 0.2, yaw_error: float = 0.1, settle_time: float = 0.5,
                 cooldown: int = 25) -> None:
        if positioning_error < 0 or yaw_error < 0 or settle_time < 0:
            raise ValueError("positioning_error, yaw_error and relocate_settle must be >= 0")
        if int(cooldown) != cooldown or cooldown < 0:
            raise ValueError(f"relocate_cooldown must be an integer >= 0 (env steps), got {cooldown!r}")
        self.positioning_error, self.yaw_error = positioning_error, yaw_error
        self.settle_time, self.cooldown = settle_time, int(cooldown)
        self.status: str | None = None
        self.count = 0
        self.relocated = False
        self._cooldown_left = 0

    @property
    def ready(self) -> bool:
        """Whether the cooldown of the last request is over."""
        return self._cooldown_left == 0

    def reset(self, env: ToroEnv) -> None:
        """A new episode in a newly compiled scene: counters cleared, the robot's qpos looked up."""
        self.status, self.count, self.relocated, self._cooldown_left = None, 0, False, 0
        m, scene = env.model, env.episode.scene
        self._robot_q = np.ones(m.nq, dtype=bool)  # the qpos entries of the robot (not the objects')
        for body in scene.object_bodies:
            adr = m.joint(f"{body}_free").qposadr[0]
            self._robot_q[adr : adr + 7] = False

    def before_step(self, env: ToroEnv, goal: np.ndarray | None) -> None:
        """Starts (and, for this mode, finishes) a move when ``goal`` is given."""
        self.relocated = False
        if goal is not None:
            self.status = self._relocate(env, np.asarray(goal, dtype=float))
            self._cooldown_left = self.cooldown
        self._cooldown_left = max(self._cooldown_left - 1, 0)

    def info(self) -> dict[str, Any]:
        return {"locomotion": self.name, "relocations": self.count, "relocation": self.status}

    def _relocate(self, env: ToroEnv, goal: np.ndarray) -> str:
        m, d = env.model, env.data
        landing = goal + draw_positioning_error(env.np_random, self.positioning_error, self.yaw_error)
        saved = (d.qpos.copy(), d.qvel.copy())
        d.qpos[self._robot_q] = env.stand_qpos[self._robot_q]
        env._place_robot(landing)
        if self._clashes(env):  # the robot would stand in the table or on the object: refuse, restore
            d.qpos[:], d.qvel[:] = saved
            mujoco.mj_forward(m, d)
            return "refused"
        env.wbc.fingers["r"].reset(0.0)
        env._hold()
        env.wbc.step(env.targets, int(round(self.settle_time / m.opt.timestep)))
        self.count += 1
        self.relocated = True
        return "done"

    @staticmethod
    def _clashes(env: ToroEnv) -> bool:
        """Whether a robot geom touches anything but the floor (robot geoms never touch each other)."""
        geoms = env.data.contact.geom[: env.data.ncon]
        robot = np.isin(geoms, env.robot_geoms)
        return bool(np.any(robot.any(axis=1) & ~(geoms == env.floor_geom).any(axis=1)))
