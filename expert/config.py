"""Settings of the scripted expert (:class:`ExpertConfig`) and its baselines."""

from __future__ import annotations

from dataclasses import dataclass, field

from expert.planning import RRT_ITERATIONS
from expert.selection import SelectionWeights

BASELINES = ("full", "no_reposition", "single_grasp", "no_cube", "nearest_base")
#: The uncertainty cube where the robot walks to its base (v1) [m]: twice the p95 of the walks' final
#: pelvis error plus the p95 yaw error's sweep at a grasp 0.6 m from the pelvis, rounded up to a
#: centimetre (``python benchmarks/walk_cube.py RESULTS.csv ...`` over the ``walk_errors`` of v1 runs;
#: the README's "The expert in v1" has the numbers). The paper's 20 cm is the ``relocate`` mode's.
WALK_CUBE = 0.05


@dataclass(frozen=True)
class ExpertConfig:
    """Settings of the scripted expert.

    Attributes:
        baseline: one of :data:`BASELINES`.
        weights: grasp quality weights (paper: 0.7 capability, 0.3 closeness).
        cube: side of the grasping region of Algorithm 1, the positioning uncertainty where the
            robot is put at its base (``relocate``, v0: the env's ``positioning_error``, the paper's 20 cm) [m].
        walk_cube: the same where the robot walks to its base (``env.unwrapped.locomotion`` is a walk, v1):
            the walks' measured error (:data:`WALK_CUBE`) [m].
        max_relocations: repositionings per episode before giving up.
        max_attempts: grasp executions per episode before giving up.
        candidates: best-ranked grasps that get IK and motion planning per attempt.
        plan_iterations: RRT-Connect's budget per plan [iterations]; a budget of work, not of
            time, and each plan seeded from its inputs (:meth:`expert.planning.ChainPlanner.plan`),
            so that a plan does not depend on the machine's load or on the episodes run before.
        ik_iterations: IK budget per pose in attempt-iterations (:class:`~expert.ik.IKResult`):
            1250 is about 10 ms of the solver's CPU time on the project's machine (8 us each). A
            budget of work, not of time, so that the same episode makes the same choices on any
            machine and under any load (the same command gives the same table).
        lift: lift of the hand after closing [m].
        close_time: time given to the hand to close [s].
        hold_time: time the object is held up [s].
        camera_settle: env steps to wait for a fresh camera frame.
        press: how far the hand moves past the grasp pose along a downward approach before
            closing, so the palm pins the object to the table while the fingers close [m].
        approach_time: duration of the straight move from the pre-grasp to the grasp [s].
        settle_steps: env steps the hand rests at the grasp pose before closing.
        spacing: grasp spacing (linear [m], angular [rad]) for ``plan_grasps``; None: the hand's default.
        retreat: after a failed grasp, take the arm back to its start posture before looking again
            (off by default: in a 25-episode trial it caused falls).
        safe_edge_distance: the grasp planner's least distance of a finger from an object edge [m]
            (0.015 leaves no top grasp on boxes under about 5 cm; 0.008 did not raise the success
            rate in a 50-episode trial).
        fallback_safe_edge_distance: the safe edge distance of a second grasp planning on boxes,
            whose grasps are added on the faces the first gives none (faces under about 5 cm);
            not below ``safe_edge_distance`` disables it [m].
        transit_clearance: least distance of the open hand's sphere model from the target along
            the planned transit to the pre-grasp [m] (the hand's tracking error; a knocked sphere
            rolls off the table).
        transit_speed: fraction of the joint speed limits that the planned transit uses (0.8
            gave 4 falls in 100 episodes, the fast arm swing throwing the robot off balance or the
            lagging hand into the table; 0.55 gave 1).
        reach_tolerance: a hand farther than this from the grasp pose at the end of the approach
            has not got there; the grasp counts as failed ("not_reached") without closing [m].
        grip_closed: finger closure (:meth:`~toro_envs.readout.RobotReadout.finger_closure`, fraction
            of the closed limit) above which the hand has closed on nothing [1].
        grip_open: finger closure below which the opening hand counts as open [1].
        reach_wait_steps: env steps a hand that lags at the end of the approach gets to reach the
            grasp pose (15 x 20 ms = 0.3 s).
        press_time: duration of the move from the grasp pose to the pressed pose [s].
        lift_time: duration of the lift after closing, and of putting a lifted object back [s].
        back_off_time: duration of the move back to the pre-grasp after a failed grasp [s].
        open_time: the most time the hand gets to open after a failed grasp, in units of
            ``close_time`` [1]; it opens at least ``open_min_steps`` env steps.
        open_min_steps: env steps the hand opens at least before its closure is looked at.
        find_table: find the table by its AprilTag (:mod:`expert.stages.localize`) at the start and
            after every relocation, never reading its true frame (the default); False is the oracle
            baseline: the table's semantics from ``info["table"]`` (``expert.evaluate --no-find-table``).
        max_steps: env steps after which the expert ends the episode itself (failure "step budget",
            e.g. to bound a test); None: only the env ends it (its time limit, a fall).
        max_approach_jump: largest change of a joint angle between the IK solutions at the
            pre-grasp and at the grasp [rad]; more means two IK branches, and the pre-grasp is
            solved again from the grasp's solution (else the candidate is not executable).
        min_tcp_height: a top grasp of a box whose TCP is lower above the table plane is raised to
            this height [m], so that the closing thumb's arc (it reaches about 3 cm past the TCP)
            stays above the table; 0 disables. Round objects are not raised: they squeeze out of a
            grasp above their middle (a sphere in reach dropped).
        thumb_offset: the most a grasp is moved along +y_tcp [m], so that the thumb lands on the
            object: the thumb closes in the plane y_tcp = -3.2 cm of the TCP frame, beside the
            fingers (y_tcp -2.8 ... +2.8 cm), and on a narrow object centred at the TCP it only
            grazes its side (a 4-5 cm box or a lying cylinder is lifted by fingers and palm alone,
            without the thumb, which is no grasp; a small sphere is pushed out sideways). Each
            grasp is moved just so far that the thumb's plane is 1 cm inside the object
            (:func:`expert.grasps.thumb_shifts`), spheres by the whole amount. None: half the thumb's offset
            from the fingers' middle, read from the hand model (1.6 cm); 0 disables.
    """

    baseline: str = "full"
    weights: SelectionWeights = field(default_factory=SelectionWeights)
    cube: float = 0.20
    walk_cube: float = WALK_CUBE
    max_relocations: int = 3
    max_attempts: int = 3
    candidates: int = 6
    plan_iterations: int = RRT_ITERATIONS
    ik_iterations: int = 1250
    lift: float = 0.15
    close_time: float = 0.9
    hold_time: float = 1.3
    camera_settle: int = 1
    press: float = 0.015
    approach_time: float = 0.6
    settle_steps: int = 0
    spacing: tuple[float, float] | None = None
    retreat: bool = False
    safe_edge_distance: float = 0.015
    min_tcp_height: float = 0.04
    thumb_offset: float | None = None
    fallback_safe_edge_distance: float = 0.008
    transit_clearance: float = 0.03
    transit_speed: float = 0.55
    reach_tolerance: float = 0.025
    grip_closed: float = 0.93
    grip_open: float = 0.1
    reach_wait_steps: int = 15
    press_time: float = 0.3
    lift_time: float = 0.7
    back_off_time: float = 0.6
    open_time: float = 1.2
    open_min_steps: int = 15
    max_approach_jump: float = 0.8
    max_steps: int | None = None
    find_table: bool = True

    def __post_init__(self) -> None:
        if self.baseline not in BASELINES:
            raise ValueError(f"baseline={self.baseline!r} is not valid; valid values: {', '.join(BASELINES)}")
        if not self.cube > 0:
            raise ValueError("cube must be positive")
        if not self.walk_cube > 0:
            raise ValueError(f"walk_cube must be positive [m], got {self.walk_cube!r}")
        if not (isinstance(self.plan_iterations, int) and self.plan_iterations >= 1):
            raise ValueError(f"plan_iterations must be an integer >= 1, got {self.plan_iterations!r}")
        if not (isinstance(self.ik_iterations, int) and self.ik_iterations >= 1):
            raise ValueError(f"ik_iterations must be an integer >= 1, got {self.ik_iterations!r}")
        if self.max_steps is not None and not self.max_steps >= 1:
            raise ValueError(f"max_steps must be None or >= 1, got {self.max_steps!r}")
