"""The expert's state: what it brings to every episode, and the one context an episode's stages share.

* :class:`ExpertParts`: built once by :class:`~expert.policy.GraspExpert` (settings, the
  capability map, the hand models, the thumb geometry).
* :class:`PlanningTools`: the planning structures of one compiled scene (collision checker,
  RRT-Connect, kinematics, IK, speed limits), built from the env's planning model.
* :class:`EpisodeContext`: everything one episode has seen, decided and sent. The stages
  (:mod:`expert.stages`) read and write only it; the policy sequences them.
* :class:`EpisodeLog`: what one episode did, one row of ``results.csv``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from expert.config import ExpertConfig
    from expert.grasps import HandSpec
    from expert.ik import IKSolver
    from expert.perception import ParsedScene, Plane, Primitive
    from expert.perception.tags import TagDetector
    from expert.planning import ChainPlanner, SceneCollisionChecker, WholeBodyKinematics
    from expert.selection import HandSpheres
    from expert.stages.localize import TableEstimate
    from reachability import CapabilityMap
    from toro_envs.readout import RobotReadout
    from toro_envs.robot import Robot


@dataclass
class EpisodeLog:
    """What one episode did; one row of ``results.csv``."""

    seed: int
    success: bool = False
    failure: str = ""
    object_kind: str = ""  # the kind perception found (the true kind is not known to the expert)
    relocations: int = 0
    attempts: int = 0
    grasps_generated: int = 0
    grasps_collision_free: int = 0
    grasps_reachable: int = 0
    grasps_executable: int = 0
    perception_s: float = 0.0
    localize_s: float = 0.0  # finding the table's tag (images, detection)
    sightings: int = 0  # times the table's tag was found
    planning_s: float = 0.0
    rank_bases_s: float = 0.0
    wall_s: float = 0.0
    sim_s: float = 0.0
    fell: bool = False
    termination: str = ""
    plan_failures: dict = field(default_factory=dict)  # why candidate grasps were not executable
    outcomes: list = field(default_factory=list)  # outcome of each grasp execution
    # each finished walk's pelvis error against the base asked for, [distance m, yaw rad]
    # (info["walk_error"], v1: the simulator's measurement for the table, never used by the expert)
    walk_errors: list = field(default_factory=list)
    # simulated time [s] by phase: search (the tag), walk (from afar to the table: the stand-off or the
    # first base), perceive, reposition (moves between the table's bases), grasp
    phase_sim_s: dict = field(default_factory=dict)
    walk_refusals: list = field(default_factory=list)  # info["relocation_refusal"] of refused search / approach walks
    # the table frame (x, y, yaw) the expert acted on at each grasp execution (its estimate, controller frame)
    table_at_grasp: list = field(default_factory=list)


@dataclass(frozen=True)
class ExpertParts:
    """What the expert brings to every episode (built once, never changed by an episode).

    Attributes:
        config: the settings.
        cmap: the capability map of the manipulation chain.
        hand: the grasp planner's hand (safe edge distance ``config.safe_edge_distance``).
        narrow_hand: the same hand with the fallback's smaller safe edge distance, or None.
        spheres: the open hand's sphere model in its TCP frame (collision checks).
        thumb_y: the thumb's closing plane y_tcp in the TCP frame [m] (negative).
        thumb_offset: the most a grasp is moved toward the thumb's side [m].
        tags: the AprilTag detector (made once: :mod:`expert.stages.localize`).
    """

    config: ExpertConfig
    cmap: CapabilityMap
    hand: HandSpec
    narrow_hand: HandSpec | None
    spheres: HandSpheres
    thumb_y: float
    thumb_offset: float
    tags: TagDetector


@dataclass(frozen=True)
class PlanningTools:
    """The planning structures of one compiled scene (the env's planning model).

    Attributes:
        model: the planning model they were built for (identity tells a new scene).
        robot: the robot description on that model.
        checker: collision checker (objects ignored; the target is checked as its primitive).
        rrt: RRT-Connect in the chain's joint box.
        kin: forward kinematics (hand pose, CoM) with the pelvis fixed.
        ik: the chain's IK.
        vmax: the chain's joint speed limits, (7,) [rad/s].
    """

    model: Any
    robot: Robot
    checker: SceneCollisionChecker
    rrt: ChainPlanner
    kin: WholeBodyKinematics
    ik: IKSolver
    vmax: np.ndarray


@dataclass
class EpisodeContext:
    """Everything one episode has seen, decided and sent; the stages share only this.

    Attributes:
        env: the environment (wrappers allowed), acted on through ``step`` only.
        readout: what the robot knows of itself in this episode's scene (``env.unwrapped.readout``).
        parts: what the expert brings (settings, maps, hand models).
        tools: the planning structures of this scene.
        log: the episode's row, filled as it goes.
        rng: the episode's generator (IK restarts, escapes from the planner's clearance).
        table_estimate: what the expert knows of the table (stored semantics, last sighting).
        table: the table's semantics in the controller's frame from the last sighting of its tag
            (:func:`expert.stages.localize.localize`); None before the first.
        obs, info: the last observation and ``info``.
        task: the task's naming of its target (``info["task"]`` at reset: ``kind``, ``colour``,
            ``text``, ``description``), or None: the target is the object nearest the work area.
        gaze: the world point the head looks at, sent with every command, (3,) [m] (set at the
            start: the work area).
        home_q: the chain's angles at the start (where a retreat goes), (7,) [rad] (set at the start).
        home_hand: the right hand's target in the pelvis frame at the start, (4, 4) (set at the start).
        done: the episode is over (the env ended it, or the step budget ran out).
        out_of_steps: the step budget (``config.max_steps``) ran out.
        steps: env steps taken.
        sim_time: simulated time, relocations' settling included [s].
        last_command: the last ``wbc_setpoint`` action sent, or None.
        scene: the parsed scene in which the target was found, or None.
        target: the target primitive (the one the task names, else the object nearest the right
            hand's work area), or None.
        failed: indices of the grasps that failed from the current base (cleared on relocation).
        plan_failures: why candidate grasps were not executable, counts by reason.
        closed_at: the hand pose where the hand closed in the current attempt, or None.
        retreated: the arm went back to its start posture once to look again.
        approached: the robot walked to the table's stand-off pose (:func:`expert.stages.search.approach`).
        refusals: relocations the env refused (they do not count).
        refused_bases: bases (x, y, yaw) whose walk was refused (not asked for again).
        last_refusal: the last refused walk, ``"refused: <info['relocation_refusal']>"``, or None.
    """

    env: Any
    readout: RobotReadout
    parts: ExpertParts
    tools: PlanningTools
    log: EpisodeLog
    rng: np.random.Generator
    table_estimate: TableEstimate
    obs: Any
    info: dict
    task: dict | None = None
    table: dict | None = None
    gaze: np.ndarray | None = None
    home_q: np.ndarray | None = None
    home_hand: np.ndarray | None = None
    done: bool = False
    out_of_steps: bool = False
    steps: int = 0
    sim_time: float = 0.0
    last_command: dict | None = None
    scene: ParsedScene | None = None
    target: Primitive | None = None
    failed: set[int] = field(default_factory=set)
    plan_failures: Counter = field(default_factory=Counter)
    closed_at: np.ndarray | None = None
    retreated: bool = False
    approached: bool = False
    refusals: int = 0
    refused_bases: list = field(default_factory=list)
    last_refusal: str | None = None

    @property
    def config(self) -> ExpertConfig:
        return self.parts.config

    @contextmanager
    def phase(self, name: str) -> Iterator[None]:
        """Adds the simulated time spent in the ``with`` block to ``log.phase_sim_s[name]``."""
        t0 = self.sim_time
        yield
        self.log.phase_sim_s[name] = round(self.log.phase_sim_s.get(name, 0.0) + self.sim_time - t0, 6)

    @property
    def plane(self) -> Plane | None:
        """The support plane of the target's scene, or None."""
        return None if self.scene is None else self.scene.plane

    @property
    def dt(self) -> float:
        """The env step [s] (the env's ``dt``)."""
        return float(self.env.unwrapped.dt)
