"""The paper's pipeline (Fig. 2) as a scripted policy: perceive, plan, act; reposition when needed.

The expert acts only through the env's public interface, exactly these parts of it (``u`` is
``env.unwrapped``):

* actions: ``wbc_setpoint`` dicts through ``env.step`` (``base_pose``/``relocate`` where
  ``env.action_space`` has them); ``env.reset(seed=...)``;
* ``info``: ``info["table"]["name"]`` only (which table's stored semantics to load, relative to
  its tag; never the table's true frame: the table is found by its tag, :mod:`expert.stages.localize`),
  ``is_success``, ``termination``, ``relocation``; ``info["task"]`` where the task names its
  target (GraspClutter); ``info["walk_error"]`` (v1) is copied into the log's ``walk_errors`` for
  the results table and used for nothing else;
* ``u.head_pointcloud(None)`` (the head camera's full-resolution cloud; with a named target
  ``u.head_pointcloud_colours(None)``, the same with each point's RGB), ``u.head_rgb()`` (its
  640 x 480 RGB image, for the tag) and ``u.gaze_point()`` (where the head looks at the start);
* ``u.readout`` (:class:`toro_envs.readout.RobotReadout`, what the robot knows of itself): pelvis,
  TCP and camera poses, its odometry's pose estimate, chain joint angles, finger closure, the
  controller targets in force, its own collision spheres, the sole corners, its configuration
  with objects unknown and the planning model (robot and tables; the checker ignores the objects);
* the env's settings: ``u.action_mode``, ``u.obs_mode``, ``u.dt``, ``u.gaze_xy``,
  ``u.positioning_error``, the locomotion mode's name (``u.locomotion.name``: a walk sets the
  uncertainty cube to ``ExpertConfig.walk_cube``) and,
  with relocation, ``u.relocate_settle``.

It never reads the object's true pose; the observations it receives are not used beyond the
head cloud.

Stages of one episode, each a module of :mod:`expert.stages` over one documented
:class:`~expert.context.EpisodeContext` (the table, the target and its parsed scene, the grasps
failed from here, the plan failures, the last command sent, the log, ...):

0. LOCALIZE (:mod:`~expert.stages.localize`; at the start and after every relocation): find the
   table by its AprilTag in the head camera's RGB image (searching with the neck where it is not
   where expected), its stored semantics placed by the tag; the odometry carries it in between.
   ``ExpertConfig(find_table=False)`` is the oracle: the table's semantics from ``info["table"]``.
   SEARCH and APPROACH (:mod:`~expert.stages.search`; at the start, with relocation): a tag not seen
   where the head looks is looked for far and near, then after a step and turns; a robot away from
   every candidate base walks to the table's stand-off pose and localizes again there
   (``TORO/ApproachGrasp-v0``, Fig. 7 (i)).
1. PERCEIVE (:mod:`~expert.stages.perceive`): look at the table's work area (then around the
   table top if nothing is found), fit primitives to the cloud with the robot's own body filtered
   out; the target is the one the task names (``info["task"]``, GraspClutter: kind and colour,
   looked up by the scene description's ``target`` section in the coloured cloud), else the object
   nearest the right hand's work area. The other objects are obstacles for grasp selection and the
   transit (:func:`expert.stages.plan.keep_out_objects`).
2. PLAN (:mod:`~expert.stages.plan`): grasps, selection (collisions, the reachability map,
   0.7 capability + 0.3 closeness, or the weights of ``ExpertConfig.weights`` over the features
   of :data:`expert.selection.FEATURES`), IK at the pre-grasp and grasp poses and an RRT-Connect path
   to the pre-grasp for the best grasps; the CoM of the planned motion is checked against the
   support polygon.
3. REPOSITION (:mod:`~expert.stages.reposition`; no reachable or no executable grasp): rank the
   table's candidate hip frames with Algorithm 1 over all non-colliding grasps, ask the env to
   relocate there (a walk in v1: wait while it walks), localize the table again and perceive again
   (bounded).
4. ACT (:mod:`~expert.stages.act`): follow the planned motion to the pre-grasp, move in, close,
   lift, hold. Failed grasps are detected from proprioception and the next grasp is tried (the
   paper's future work, here done); when the arm then hides the object from the head camera, it
   goes back to its start posture and looks again.

Grasps are moved toward the thumb's side of the TCP before selection
(:func:`expert.grasps.thumb_shifts`):
the i-limb model's thumb closes 3.2 cm beside the TCP, so that on a narrow object centred at the
TCP it only grazes the object's side.

Baselines (``ExpertConfig.baseline``): ``"full"``; ``"no_reposition"``; ``"single_grasp"`` (the
base is chosen for the single best grasp only, inverse-reachability style as in Vahrenkamp 2013 /
Burget 2015); ``"no_cube"`` (Algorithm 1 with the cube shrunk to one voxel); ``"nearest_base"``
(no reachability at all: the candidate base whose work area in front of the right hand is nearest
the perceived object, the naive "walk up to it").
"""

from __future__ import annotations

import time

import numpy as np

from expert.config import ExpertConfig
from expert.context import EpisodeContext, EpisodeLog, ExpertParts, PlanningTools
from expert.grasps import GraspSet, HandSpec
from expert.hand import HandModel
from expert.perception.tags import TagDetector
from expert.selection import HandSpheres, Selection
from expert.stages import act, command, localize, perceive, plan, reposition, search
from expert.stages.plan import GraspPlan
from reachability import CapabilityMap
from toro_envs.spatial import matrix_to_se2

__all__ = ["GraspExpert"]


class GraspExpert:
    """The scripted expert for ``TORO/Grasp-v0`` and ``TORO/GraspReposition-v0``.

    Args:
        env: the environment, made with ``action_mode="wbc_setpoint"`` and
            ``obs_mode="pointcloud"`` (wrappers allowed).
        config: settings (None: the defaults).
        cmap: the capability map (None: the shipped one).
    """

    def __init__(self, env, config: ExpertConfig | None = None, cmap: CapabilityMap | None = None) -> None:
        config = config if config is not None else ExpertConfig()
        u = env.unwrapped
        if u.action_mode != "wbc_setpoint" or u.obs_mode != "pointcloud":
            raise ValueError("the expert needs an env made with action_mode='wbc_setpoint', obs_mode='pointcloud'")
        self.env, self.config = env, config
        hand = HandModel.from_mjcf()  # the hand model, read once
        thumb_y, offset = hand.thumb_geometry()
        self.parts = ExpertParts(
            config=config, cmap=cmap if cmap is not None else CapabilityMap.load(),
            hand=HandSpec.from_hand(hand, safe_edge_distance=config.safe_edge_distance),
            narrow_hand=(HandSpec.from_hand(hand, safe_edge_distance=config.fallback_safe_edge_distance)
                         if config.fallback_safe_edge_distance < config.safe_edge_distance else None),
            spheres=HandSpheres.from_model(hand), thumb_y=thumb_y,
            thumb_offset=offset if config.thumb_offset is None else config.thumb_offset, tags=TagDetector())
        self._tools: PlanningTools | None = None

    # ---------------------------------------------------------------- the episode
    def start(self, seed: int) -> EpisodeContext:
        """``env.reset(seed=seed)`` and the new episode's context (the planning structures are
        built for the new scene), the table localized by its tag (``ctx.table`` None when not
        found: ``ctx.log.failure`` says why)."""
        obs, info = self.env.reset(seed=seed)
        readout = self.env.unwrapped.readout
        if self._tools is None or self._tools.model is not readout.planning_model().model:
            self._tools = plan.planning_tools(readout)
        ctx = EpisodeContext(env=self.env, readout=readout, parts=self.parts, tools=self._tools,
                             log=EpisodeLog(seed=seed), rng=np.random.default_rng(seed),
                             table_estimate=localize.TableEstimate.from_info(info), obs=obs, info=info,
                             task=info.get("task"))
        ctx.gaze, ctx.home_q = self.env.unwrapped.gaze_point(), command.chain_q(ctx)  # where the head looks
        ctx.home_hand = np.linalg.inv(readout.pelvis_pose()) @ command.hand_target(ctx)
        if not self.config.find_table:
            ctx.table = info["table"]
            return ctx
        with ctx.phase("search"):
            if command.has_relocation(ctx):
                search.search(ctx)  # where the head looks, far, near; then moves and looks again
            else:
                localize.localize(ctx)
        return ctx

    def run(self, seed: int) -> EpisodeLog:
        """One episode from ``env.reset(seed=seed)``."""
        t_wall = time.perf_counter()
        ctx = self.start(seed)
        while not ctx.done and self.cycle(ctx):
            pass
        return self.finish(ctx, time.perf_counter() - t_wall)

    def cycle(self, ctx: EpisodeContext) -> bool:
        """One perceive - plan - (reposition | act) cycle; False when the episode ends here."""
        log, cfg = ctx.log, ctx.config
        if ctx.table is None or log.failure:  # the table was not found or reached (the failure says why)
            return False
        # ============================== PERCEIVE ==============================
        with ctx.phase("perceive"):
            primitive, scene = perceive.perceive(ctx)
        if ctx.done:
            return False
        if primitive is None and log.attempts and not ctx.retreated:
            # After a failed grasp the hand, at the pre-grasp above the object, hides it from
            # the head camera: take the arm out of the view and look once more.
            ctx.retreated = True
            with ctx.phase("grasp"):
                return act.retreat(ctx)
        if primitive is None and not ctx.approached and command.has_relocation(ctx) and search.needs_approach(ctx):
            # not seen from afar: walk to the table's stand-off pose and look again from there
            ctx.approached = True
            with ctx.phase("walk"):
                return search.approach(ctx)
        if primitive is None:
            log.failure = "perception: " + (scene.reason if scene is not None else "no cloud")
            return False
        log.object_kind = primitive.kind
        ctx.scene, ctx.target = scene, primitive
        # ============================== PLAN ==================================
        grasps = plan.candidate_grasps(ctx, primitive, scene)
        selection = plan.select(ctx, grasps, primitive, scene)
        found = self.plan_grasp(ctx, grasps, selection) if len(selection.order) else None
        log.grasps_executable = int(found is not None)
        if found is None:
            # ============================== REPOSITION ============================
            # a move from afar (the object seen before the robot is at the table) is the walk to it
            with ctx.phase("walk" if not ctx.approached and search.needs_approach(ctx) else "reposition"):
                return self.reposition(ctx, grasps, selection)
        # ============================== ACT ===================================
        log.attempts += 1
        log.table_at_grasp.append([round(float(v), 6) for v in matrix_to_se2(ctx.table["frame"])])
        with ctx.phase("grasp"):
            outcome = act.execute(ctx, found)
        log.outcomes.append(outcome)
        if outcome in ("success", "ended"):
            log.success = outcome == "success"
            return False
        ctx.failed.add(found.index)
        if log.attempts >= cfg.max_attempts:
            log.failure = f"grasp failed ({outcome})"
            return False
        with ctx.phase("grasp"):
            return act.recover(ctx, found)

    def plan_grasp(self, ctx: EpisodeContext, grasps: GraspSet, selection: Selection) -> GraspPlan | None:
        """The first executable grasp of the target (:func:`expert.stages.plan.plan_grasp`)."""
        return plan.plan_grasp(ctx, grasps, selection, ctx.target)

    def choose_base(self, ctx: EpisodeContext, grasps: GraspSet, selection: Selection,
                    rule: str | None = None) -> np.ndarray | None:
        """The base to go to (:func:`expert.stages.reposition.choose_base`)."""
        return reposition.choose_base(ctx, grasps, selection, rule=rule)

    def reposition(self, ctx: EpisodeContext, grasps: GraspSet, selection: Selection) -> bool:
        """Moves to a better base when the rules allow; False when the episode ends here."""
        log, cfg = ctx.log, ctx.config
        if cfg.baseline == "no_reposition" or not command.has_relocation(ctx):
            log.failure = "no reachable grasp" if not len(selection.order) else "no executable grasp"
            return False
        if log.relocations >= cfg.max_relocations:
            log.failure = ("no executable grasp after repositioning" if ctx.last_refusal is None
                           else f"no executable grasp; the last walk {ctx.last_refusal}")
            return False
        base = self.choose_base(ctx, grasps, selection)
        if base is None and not ctx.approached and search.needs_approach(ctx):
            ctx.approached = True  # the target seen from afar (seed 9: no base reaches it): look from the stand-off
            return search.approach(ctx)
        if base is None:
            log.failure = ("no base with reachable grasps" if ctx.last_refusal is None
                           else f"no base with reachable grasps left; the last walk {ctx.last_refusal}")
            return False
        log.relocations += 1
        ctx.failed.clear()
        if not ctx.approached and search.needs_approach(ctx) and not search.walk_in_legs(ctx, base):
            return False  # from afar: a turn toward the base and a straight walk to before it first
        if not reposition.relocate(ctx, base):
            return False
        if ctx.info.get("relocation") == "done" and cfg.find_table:
            # the paper's cycle: where the table is from here comes from its tag, not the odometry
            return localize.localize(ctx)
        status = str(ctx.info.get("relocation"))
        if status.startswith("refused") and not ctx.env.unwrapped.positioning_error > 0:
            ctx.refused_bases.append(np.asarray(base, float))  # a walk's refusal stays: ask for another base
            ctx.last_refusal = f"refused: {ctx.info.get('relocation_refusal', '')}"
        if status.startswith("refused") and ctx.refusals < cfg.max_relocations:
            # v0: the positioning error drawn would have put the robot into the table; v1: the walk
            # was refused (its reason follows the colon). Nothing moved, so this one does not
            # count; the next request draws a new error (v0) or asks for another base.
            ctx.refusals += 1
            log.relocations -= 1
        return True

    @staticmethod
    def finish(ctx: EpisodeContext, wall_s: float) -> EpisodeLog:
        """The episode's log, completed: termination, fall, failure, plan failures, times."""
        log = ctx.log
        log.termination = str(ctx.info.get("termination") or "")
        log.fell = log.termination.startswith("fall")
        if not log.success and not log.failure:
            log.failure = log.termination or ("step budget" if ctx.out_of_steps else "time limit")
        log.plan_failures = dict(ctx.plan_failures)
        log.sim_s = ctx.sim_time
        log.wall_s = wall_s
        return log
