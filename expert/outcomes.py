"""Recorded grasp outcomes: every candidate grasp of a scene executed from the expert's grasp decision.

The expert runs a scene of ``TORO/GraspClutter-v0`` up to its grasp decision (the first time a
grasp of the target is executable from where the robot stands, after any relocations). There the
features of every valid grasp (collision-free and reachable; :data:`expert.selection.FEATURES`) are
recorded, and up to ``candidates`` executable grasps, taken in turn from the tops of a spread of
rankings (:func:`rankings`: the paper's weights, each feature alone, random weights), are each
executed from that one state in the full simulation (transit, approach, close, lift, hold:
:func:`expert.stages.act.execute`), with the outcome and why.

**How the state is saved.** Each candidate runs in a child process forked at the decision
(:func:`fork_run`): the child has an exact copy of the parent's memory, that is the MuJoCo data
(``mj_getState(mjSTATE_FULLPHYSICS)`` and the derived quantities the controller reads, the
contacts), the balancing controller's state (the piqp workspaces with their preconditioner and
last solution, kept across ticks in C++ and reused by array identity in
:class:`controllers.wrench_qp.WrenchSolver`), the env's bookkeeping, sensor generators and the
expert's episode context. ``mj_getState``/``mj_setState`` alone would restore the physics but not
the solver's C++ state nor the stale-by-one-step derived quantities (contacts) that the controller
reads at the first tick: a copy made that way takes other solver paths and drifts. The physics
state at the decision (``mj_getState(m, d, mjSTATE_FULLPHYSICS)``) is recorded per scene, and each
child checks that it starts from it (:attr:`CandidateResult.start_state_sha`).

A scene's record (:class:`SceneRecord`): its valid grasps (index in the grasp set, features), per
grasp whether it was planned and executable (1), planned and not executable (0) or not tried
(-1), its outcome ("" where not executed) and success (1, 0; -1 not executed), the rankings that
named it. A dataset (:func:`save_records`, :func:`load_records`) is an ``.npz`` of these,
concatenated, with the command and commit that made it (``made_by``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import sys
import time
import traceback
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from expert.context import EpisodeContext
from expert.grasps import GraspSet
from expert.policy import GraspExpert
from expert.selection import FEATURES, Selection, SelectionWeights, best_first, grasp_features
from expert.stages import act, plan
from expert.stages.plan import GraspPlan
from toro_envs import constants as C

#: What a dataset file's ``format`` entry says.
OUTCOMES_FORMAT = "toro-envs grasp outcomes"
#: Random weight vectors in :func:`rankings` (beside the paper's and the single features).
RANDOM_RANKINGS = 4
#: The physics state a decision is saved as (``mj_getState``).
STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


def physics_state(env) -> np.ndarray:
    """``mj_getState(m, d, mjSTATE_FULLPHYSICS)`` of the env's simulation, (n,)."""
    u = env.unwrapped
    out = np.empty(mujoco.mj_stateSize(u.model, STATE_SPEC))
    mujoco.mj_getState(u.model, u.data, out, STATE_SPEC)
    return out


def state_sha(state: np.ndarray) -> str:
    """sha256 of a physics state's bytes (equal states, equal digests)."""
    return hashlib.sha256(np.ascontiguousarray(state, dtype=np.float64).tobytes()).hexdigest()


def fork_run(fn: Callable[[], dict]) -> dict:
    """Runs ``fn`` in a child process forked now (an exact copy of this process' state) and returns
    its JSON-able result; nothing the child does reaches this process.

    Raises:
        RuntimeError: the child failed (its traceback is printed on stderr).
    """
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: it must never return into the parent's stack, whatever happens
        os.close(read)
        status = 1
        try:
            with os.fdopen(write, "wb") as pipe:
                pipe.write(json.dumps(fn()).encode())
            status = 0
        except BaseException:  # noqa: BLE001 - reported, then the child exits (never continues the parent's code)
            traceback.print_exc()
            sys.stderr.flush()
        finally:
            os._exit(status)
    os.close(write)
    with os.fdopen(read, "rb") as pipe:
        payload = pipe.read()
    _, status = os.waitpid(pid, 0)
    if os.waitstatus_to_exitcode(status) != 0 or not payload:
        raise RuntimeError(f"a forked candidate run failed (exit {os.waitstatus_to_exitcode(status)}); "
                           "its traceback is above on stderr")
    return json.loads(payload)


@dataclass
class CandidateResult:
    """One grasp executed from the decision state.

    Attributes:
        outcome: :data:`expert.stages.act.OUTCOMES` ("ended": the env ended the episode, see
            ``termination``).
        success: the env counted the grasp (``info["is_success"]``).
        termination: the env's termination reason, "" if none (e.g. ``neighbour_dropped``).
        object_qpos: the final free-joint positions of every object (7 per object) [m, quaternion].
        sim_s: simulated time of the execution [s].
        start_state_sha: digest of the physics state the execution started from (:func:`state_sha`).
    """

    outcome: str
    success: bool
    termination: str
    object_qpos: list
    sim_s: float
    start_state_sha: str


def object_qpos(env) -> np.ndarray:
    """The free joints' positions of everything but the robot (7 per object), (7 K,)."""
    m, d = env.unwrapped.model, env.unwrapped.data
    robot = m.joint(C.FREE_JOINT).id
    adr = [m.jnt_qposadr[j] for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE and j != robot]
    return np.concatenate([d.qpos[a : a + 7] for a in adr]) if adr else np.zeros(0)


def executed_success(ctx: EpisodeContext, outcome: str) -> bool:
    """Whether an execution that ended with ``outcome`` counts as a success: the env counted the
    grasp (``info["is_success"]``) or the expert's stages report one."""
    return bool(ctx.info.get("is_success")) or outcome == "success"


def execute_candidate(ctx: EpisodeContext, grasp_plan: GraspPlan) -> CandidateResult:
    """Executes ``grasp_plan`` here (changes the simulation): transit, approach, close, lift, hold."""
    start = state_sha(physics_state(ctx.env))
    t0 = ctx.sim_time
    outcome = act.execute(ctx, grasp_plan)
    return CandidateResult(outcome=outcome, success=executed_success(ctx, outcome),
                           termination=str(ctx.info.get("termination") or ""),
                           object_qpos=object_qpos(ctx.env).tolist(), sim_s=float(ctx.sim_time - t0),
                           start_state_sha=start)


def execute_forked(ctx: EpisodeContext, grasp_plan: GraspPlan) -> CandidateResult:
    """:func:`execute_candidate` in a forked child: the state here stays the decision's."""
    return CandidateResult(**fork_run(lambda: dataclasses.asdict(execute_candidate(ctx, grasp_plan))))


def all_features(ctx: EpisodeContext, grasps: GraspSet, selection: Selection) -> dict[str, np.ndarray]:
    """Every feature of :data:`FEATURES` of each grasp, (N,) each: the selection's capability and
    closeness and the others from the same scene inputs as :func:`expert.stages.plan.select`."""
    scene, target = ctx.scene, ctx.target
    others = [o for o in scene.objects if o is not target]
    extra = grasp_features(grasps, FEATURES[2:], ctx.parts.spheres, plane=scene.plane, neighbours=others,
                           obstacles=plan.obstacles_apart_from(scene.obstacles, target),
                           max_opening=ctx.parts.hand.max_opening)
    return {"capability": selection.capability, "closeness": selection.closeness, **extra}


def ranked(valid: np.ndarray, features: dict[str, np.ndarray], weights: SelectionWeights) -> np.ndarray:
    """Indices of the valid grasps best first by ``weights`` (:func:`expert.selection.best_first`)."""
    return best_first(valid, weights.quality(features))


def rankings(seed: int) -> dict[str, SelectionWeights]:
    """The spread of rankings whose tops a scene's candidates come from: the paper's weights, each
    feature alone, and :data:`RANDOM_RANKINGS` random weights (Dirichlet(1), seeded by ``seed``)."""
    out = {"paper": SelectionWeights()}
    for i, name in enumerate(FEATURES):
        out[name] = SelectionWeights.from_vector(np.eye(len(FEATURES))[i])
    rng = np.random.default_rng([seed, 16])
    for k in range(RANDOM_RANKINGS):
        out[f"random{k}"] = SelectionWeights.from_vector(rng.dirichlet(np.ones(len(FEATURES))))
    return out


@dataclass
class SceneRecord:
    """A scene's grasp decision and its candidates' outcomes (module docstring).

    Attributes:
        seed: the scene's seed (``env.reset(seed=...)``).
        status: "decided", or why the expert reached no grasp decision (its failure).
        grasp_index: (N,) the valid grasps' indices in the grasp set, ascending (the arrays below
            are in this order, so a position's rank among ties is its grasp index's).
        features: (N, F) their features, :data:`FEATURES` order.
        executable: (N,) int8, 1 planned and executable, 0 planned and not, -1 not tried.
        success: (N,) int8, 1 / 0 for the executed ones, -1 not executed.
        outcome: (N,) the executed ones' outcome (``termination`` after a colon where the env
            ended the episode), "" elsewhere.
        named_by: (N,) the rankings (:func:`rankings`) whose top named the grasp, comma-separated.
        state: the decision's physics state (``mj_getState``, :data:`STATE_SPEC`).
        wall_s: the scene's wall time, decision and executions [s].
    """

    seed: int
    status: str
    grasp_index: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    features: np.ndarray = field(default_factory=lambda: np.zeros((0, len(FEATURES))))
    executable: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))
    success: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))
    outcome: np.ndarray = field(default_factory=lambda: np.zeros(0, "<U64"))
    named_by: np.ndarray = field(default_factory=lambda: np.zeros(0, "<U128"))
    state: np.ndarray = field(default_factory=lambda: np.zeros(0))
    wall_s: float = 0.0


@dataclass
class Decision:
    """The expert stopped at its grasp decision: the context, the grasps, the selection (paper
    ranking), all features, the expert's own executable choice (``chosen``) and the grasps planned
    from here since."""

    ctx: EpisodeContext
    grasps: GraspSet
    selection: Selection
    features: dict[str, np.ndarray]
    chosen: GraspPlan
    tried: set[int] = field(default_factory=set)  # grasps planned (IK and RRT) from here

    @property
    def valid(self) -> np.ndarray:
        return self.selection.collision_free & self.selection.reachable

    def plan(self, index: int) -> GraspPlan | None:
        """IK and RRT for grasp ``index`` alone (the expert's planning), None: not executable."""
        if index == self.chosen.index:
            return self.chosen
        one = dataclasses.replace(self.selection, order=np.array([index]))
        return plan.plan_grasp(self.ctx, self.grasps, one, self.ctx.target)


class DecisionExpert(GraspExpert):
    """The expert, stopped at its first grasp decision (:meth:`decide`)."""

    def __init__(self, env, config=None, cmap=None) -> None:
        super().__init__(env, config, cmap)
        self._decision: Decision | None = None

    def decide(self, seed: int) -> tuple[Decision | None, EpisodeContext]:
        """Runs the episode of ``seed`` up to the grasp decision; (None, ctx) when the episode ends
        before one (``ctx.log.failure`` says why)."""
        self._decision = None
        ctx = self.start(seed)
        while not ctx.done and self.cycle(ctx):
            pass
        if self._decision is None:
            self.finish(ctx, 0.0)
        else:
            ctx.done = False  # paused at the decision, not over: a grasp can be executed from here
        return self._decision, ctx

    def plan_grasp(self, ctx: EpisodeContext, grasps: GraspSet, selection: Selection) -> GraspPlan | None:
        found = super().plan_grasp(ctx, grasps, selection)
        if found is None:
            return None
        self._decision = Decision(ctx, grasps, selection, all_features(ctx, grasps, selection), found)
        ctx.done = True  # stop here: the cycle goes on to reposition, which declines (below)
        return None

    def reposition(self, ctx: EpisodeContext, grasps: GraspSet, selection: Selection) -> bool:
        if self._decision is not None:
            return False
        return super().reposition(ctx, grasps, selection)


def interleaved(orders: list[np.ndarray]) -> list[int]:
    """The first entry of every order, then every second entry, ..., each index once."""
    out, seen = [], set()
    for depth in range(max((len(o) for o in orders), default=0)):
        for o in orders:
            if depth < len(o) and int(o[depth]) not in seen:
                seen.add(int(o[depth]))
                out.append(int(o[depth]))
    return out


def plan_candidates(decision: Decision, orders: dict[str, np.ndarray], candidates: int) -> dict[int, GraspPlan]:
    """Plans grasps in :func:`interleaved` order of the rankings until ``candidates`` are
    executable (or every valid grasp is tried); the executable ones' plans by grasp index (the
    grasps tried are added to ``decision.tried``)."""
    plans: dict[int, GraspPlan] = {}
    for g in interleaved(list(orders.values())):  # each ranking's best first, then each one's second, ...
        if len(plans) >= candidates:
            break
        found = decision.plan(g)
        decision.tried.add(g)
        if found is not None:
            plans[g] = found
    return plans


def record_scene(expert: DecisionExpert, seed: int, candidates: int = 6) -> SceneRecord:
    """The scene of ``seed``: its decision and up to ``candidates`` executable grasps executed
    from it, each in a forked child (module docstring)."""
    t0 = time.perf_counter()
    decision, ctx = expert.decide(seed)
    if decision is None:
        return SceneRecord(seed, status=ctx.log.failure or "no decision", wall_s=time.perf_counter() - t0)
    state = physics_state(ctx.env)
    valid = decision.valid
    index = np.flatnonzero(valid)
    where = {int(g): i for i, g in enumerate(index)}
    n = len(index)
    executable, success = np.full(n, -1, np.int8), np.full(n, -1, np.int8)
    outcome, named = np.full(n, "", "<U64"), [[] for _ in range(n)]
    orders = {name: ranked(valid, decision.features, w) for name, w in rankings(seed).items()}
    plans = plan_candidates(decision, orders, candidates)
    for g in decision.tried:
        executable[where[g]] = int(g in plans)
    for name, order in orders.items():  # the ranking's first executable grasp among those planned
        top = next((int(g) for g in order if executable[where[int(g)]] == 1), None)
        if top is not None:
            named[where[top]].append(name)
    for g, grasp_plan in plans.items():
        res = execute_forked(ctx, grasp_plan)
        if res.start_state_sha != state_sha(state):
            raise RuntimeError(f"seed {seed}: a candidate did not start from the decision's state")
        i = where[g]
        success[i] = int(res.success)
        outcome[i] = res.outcome + (f":{res.termination}" if res.termination else "")
    feats = np.stack([decision.features[f][index] for f in FEATURES], axis=1)
    return SceneRecord(seed, "decided", index, feats, executable, success, outcome,
                       np.array([",".join(v) for v in named], "<U128"), state, time.perf_counter() - t0)


def save_records(path, records: list[SceneRecord], made_by: dict) -> None:
    """Writes scene records as one ``.npz`` (no pickles): per-grasp arrays concatenated, with
    ``scene_start`` offsets, and ``made_by`` (command, commit, settings) as JSON."""
    starts = np.cumsum([0] + [len(r.grasp_index) for r in records])
    state_starts = np.cumsum([0] + [len(r.state) for r in records])

    def cat(name: str, empty: np.ndarray) -> np.ndarray:
        parts = [getattr(r, name) for r in records]
        return np.concatenate(parts) if parts else empty

    np.savez_compressed(
        path, format=np.array(OUTCOMES_FORMAT), made_by=np.array(json.dumps(made_by)),
        features_names=np.array(FEATURES), seed=np.array([r.seed for r in records], int),
        status=np.array([r.status for r in records], "<U128"), wall_s=np.array([r.wall_s for r in records]),
        scene_start=starts, state_start=state_starts,
        grasp_index=cat("grasp_index", np.zeros(0, int)), features=cat("features", np.zeros((0, len(FEATURES)))),
        executable=cat("executable", np.zeros(0, np.int8)), success=cat("success", np.zeros(0, np.int8)),
        outcome=cat("outcome", np.zeros(0, "<U64")), named_by=cat("named_by", np.zeros(0, "<U128")),
        state=cat("state", np.zeros(0)))


def load_records(path) -> tuple[list[SceneRecord], dict]:
    """Reads a dataset of :func:`save_records` (``allow_pickle=False``); (records, made_by).

    Raises:
        ValueError: not such a file, or its features are not :data:`FEATURES` (rebuild it with
            ``python -m expert.record_outcomes``), or a scene's grasp indices are not ascending.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"outcomes file {str(path)!r}: no such file "
                         "(record one with python -m expert.record_outcomes)")
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:  # not an .npz (np.load's own message)
        raise ValueError(f"outcomes file {str(path)!r}: not a grasp-outcomes file ({err}); record one with "
                         "python -m expert.record_outcomes") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise ValueError(f"outcomes file {str(path)!r}: one array, not a grasp-outcomes file (format "
                         f"{OUTCOMES_FORMAT!r}); record one with python -m expert.record_outcomes")
    with z:
        if "format" not in z or str(z["format"]) != OUTCOMES_FORMAT:
            raise ValueError(f"outcomes file {str(path)!r}: not a grasp-outcomes file (format {OUTCOMES_FORMAT!r})")
        if tuple(z["features_names"].tolist()) != FEATURES:
            raise ValueError(f"outcomes file {str(path)!r}: features {z['features_names'].tolist()} are not "
                             f"{list(FEATURES)}; record it again with python -m expert.record_outcomes")
        a = {k: z[k] for k in z.files}
    records = []
    for s, seed in enumerate(a["seed"]):
        lo, hi = a["scene_start"][s], a["scene_start"][s + 1]
        slo, shi = a["state_start"][s], a["state_start"][s + 1]
        if np.any(np.diff(a["grasp_index"][lo:hi]) <= 0):
            raise ValueError(f"outcomes file {str(path)!r}: the grasp indices of seed {int(seed)} are not ascending; "
                             "record it again with python -m expert.record_outcomes")
        records.append(SceneRecord(int(seed), str(a["status"][s]), a["grasp_index"][lo:hi], a["features"][lo:hi],
                                   a["executable"][lo:hi], a["success"][lo:hi], a["outcome"][lo:hi],
                                   a["named_by"][lo:hi], a["state"][slo:shi], float(a["wall_s"][s])))
    return records, json.loads(str(a["made_by"]))
