"""Evaluation CLI: runs the scripted expert for N seeded episodes and writes benchmark tables.

    python -m expert.evaluate --env TORO/GraspReposition-v0 --episodes 100 --seed 0 --out runs/eval \\
        [--baseline full|no_reposition|single_grasp|no_cube|nearest_base|all] [--video] [--workers N]
        [--weights FILE] [--no-find-table]

Writes into ``--out``: ``results.csv`` (one row per finished episode, appended as it goes, so an
interrupted run keeps what finished and a re-run resumes), ``run_config.json`` (the env and its
arguments, and the provenance of every run into the folder: ``toro_envs/provenance.py``),
``summary.json``, ``table.md`` (success rate with a 95 % Wilson interval by object kind and by
baseline) and ``success_by_kind.png``. ``--weights FILE`` runs the expert with the grasp-selection
weights of a weights file (:meth:`expert.selection.SelectionWeights.load`; recorded in
``run_config.json``). ``--no-find-table`` is the oracle baseline: the expert reads the table's
frame from ``info["table"]`` instead of finding it by its tag (``ExpertConfig.find_table``; the
default finds it; recorded in ``run_config.json``).
The referee (this CLI, not the expert) reads the true object kind from the env for the table.

``--workers N`` (N > 1) runs the episodes on N Ray actors (``ray.init(num_cpus=N)`` on this
machine, or the cluster of ``RAY_ADDRESS``: :mod:`expert.parallel`); rows are written as episodes
end, in the order they end. The rows are the same as those of a run in one process for the same
seeds, but for the timing columns (:data:`TIMING_COLUMNS`): the expert's IK and RRT run on
iteration budgets and each plan is seeded from its inputs.

MuJoCo reads ``MUJOCO_GL`` once, when it is first imported: :func:`main` sets it (default ``egl``,
offscreen) before it imports the env and the expert, so that importing this module has no side
effect and the simulator and the expert are imported only by the functions that run episodes.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import functools
import json
import os
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import load_env_creator
from tqdm import tqdm

import toro_envs
from toro_envs.provenance import provenance

#: Columns of ``results.csv`` that measure time spent [s]: they differ between runs of the same
#: episodes (load, machine); every other column is the same for the same seeds.
TIMING_COLUMNS = ("perception_s", "planning_s", "rank_bases_s", "localize_s", "wall_s")
#: Columns the referee adds from the env's truth, for reporting only (the expert never reads them):
#: the error of the table frame the expert acted on at each grasp execution (its estimate from the
#: tag and the odometry) against the true one, position [mm] and heading [deg], JSON lists.
REFEREE_COLUMNS = ("loc_error_mm", "loc_error_deg")
#: The phases of ``phase_sim_s`` (:class:`expert.context.EpisodeLog`), in the tables' order.
PHASES = ("search", "walk", "perceive", "reposition", "grasp")
#: Columns of the log that hold lists or dicts, written as JSON.
JSON_COLUMNS = ("plan_failures", "phase_sim_s", "walk_refusals", "table_at_grasp", "walk_errors")
#: The env arguments the expert sets itself: its interface (setpoint actions, the head camera's cloud
#: taken on demand), not a setting of the run, so ``--env-kwargs`` may not change them.
EXPERT_ENV_KWARGS = {"obs_mode": "pointcloud", "action_mode": "wbc_setpoint", "camera_fps": None}


def grasp_env_ids() -> list[str]:
    """The registered ids whose env is a grasp task (a :class:`toro_envs.envs.GraspEnv`): the ones the
    expert does (not Balance or Reach)."""
    from toro_envs.envs import GraspEnv  # imports MuJoCo, which fixes its GL backend: after main() chose it

    return [i for i in toro_envs.ENV_IDS if issubclass(load_env_creator(gym.spec(i).entry_point), GraspEnv)]


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate."""
    if n == 0:
        return 0.0, 0.0
    p = successes / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return float(max(0.0, centre - half)), float(min(1.0, centre + half))


def _first_episode(episode: int) -> bool:
    return episode == 0


def read_rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def record_run(path: Path, config: dict) -> None:
    """Writes ``config`` (what makes episodes comparable: the env and its arguments) to ``path``,
    with this run's provenance (package versions, CPU, git commit, date) appended to its
    ``"runs"``, one record per run that added episodes to the folder.

    Raises:
        ValueError: ``path`` holds another configuration (its episodes must not mix with these).
    """
    saved = json.loads(path.read_text()) if path.exists() else {}
    if saved and {k: v for k, v in saved.items() if k != "runs"} != config:
        raise ValueError(f"{path.parent} holds episodes of another configuration "
                         f"({json.dumps({k: v for k, v in saved.items() if k != 'runs'})}): use another --out")
    path.write_text(json.dumps({**config, "runs": [*saved.get("runs", []), provenance()]}, indent=1))


class EpisodeRunner:
    """One baseline's env and expert in one process; ``runner(seed)`` runs that episode and
    returns its row of ``results.csv`` (the work of a worker, :mod:`expert.parallel`).

    Args:
        env_id, env_kwargs: the env (``env_kwargs`` go to ``gym.make``, see :func:`run`).
        baseline: the expert's baseline.
        video_dir: record the first episode into this folder; None: no video.
        weights: the expert's grasp-selection weights (``expert.selection.SelectionWeights``); None:
            the paper's.
        find_table: the expert finds the table by its tag (``ExpertConfig.find_table``); False: the
            oracle, it reads the table's frame from ``info["table"]``.
    """

    def __init__(self, env_id: str, env_kwargs: dict, baseline: str, video_dir: Path | None = None,
                 weights=None, find_table: bool = True) -> None:
        import gymnasium as gym

        from expert.config import ExpertConfig
        from expert.policy import GraspExpert

        kwargs = expert_env_kwargs(env_kwargs)
        env = gym.make(env_id, **kwargs, **({"render_mode": "rgb_array"} if video_dir else {}))
        if video_dir:
            env = gym.wrappers.RecordVideo(env, str(video_dir), episode_trigger=_first_episode, disable_logger=True)
        cube = {"cube": float(env_kwargs["positioning_error"])} if env_kwargs.get("positioning_error") else {}
        chosen = {"weights": weights} if weights is not None else {}
        self.env, self.baseline = env, baseline
        self.expert = GraspExpert(env, ExpertConfig(baseline=baseline, find_table=find_table, **cube, **chosen))

    def __call__(self, seed: int) -> dict:
        log = self.expert.run(seed)
        row = {"baseline": self.baseline, "true_kind": self.env.unwrapped.object_spec.kind, **dataclasses.asdict(log)}
        row.update(localization_errors(log.table_at_grasp, self.env.unwrapped.table_info()["frame"]))
        for key in JSON_COLUMNS:
            row[key] = json.dumps(row[key])
        return row

    def close(self) -> None:
        self.env.close()


def expert_env_kwargs(env_kwargs: dict) -> dict:
    """The ``gym.make`` arguments of the expert's env: ``env_kwargs`` and :data:`EXPERT_ENV_KWARGS`.

    Raises:
        ValueError: ``env_kwargs`` is not a dict, or sets an argument of :data:`EXPERT_ENV_KWARGS`.
    """
    if not isinstance(env_kwargs, dict):
        raise ValueError(f"env_kwargs must be a JSON object of gym.make arguments, e.g. "
                         f"'{{\"positioning_error\": 0.4}}', got {env_kwargs!r}")
    fixed = sorted(set(env_kwargs) & set(EXPERT_ENV_KWARGS))
    if fixed:
        raise ValueError(f"env_kwargs may not set {', '.join(fixed)}: the expert's interface is "
                         f"{EXPERT_ENV_KWARGS}")
    return {**EXPERT_ENV_KWARGS, **env_kwargs}


def check_env_kwargs(env_id: str, env_kwargs: dict) -> None:
    """Makes (and closes) the expert's env with ``env_kwargs``, so that an argument the env does not
    take or a bad value fails before anything is written into the output folder.

    Raises:
        ValueError: see :func:`expert_env_kwargs`; or the env rejects the arguments (its message).
    """
    kwargs = expert_env_kwargs(env_kwargs)
    try:
        env = gym.make(env_id, **kwargs)
    except TypeError as err:  # e.g. an argument that the env's constructor does not take
        raise ValueError(f"env_kwargs {env_kwargs}: {err}") from None
    env.close()


def localization_errors(estimates: list, truth: np.ndarray) -> dict:
    """The :data:`REFEREE_COLUMNS` of a row: each estimated table frame (x, y, yaw) against the
    true one (4, 4), as JSON lists."""
    from toro_envs.spatial import matrix_to_se2

    true = matrix_to_se2(truth)
    mm = [round(1000 * float(np.hypot(*(np.asarray(e[:2]) - true[:2]))), 2) for e in estimates]
    deg = [round(abs(float(np.degrees(np.angle(np.exp(1j * (e[2] - true[2])))))), 3) for e in estimates]
    return {"loc_error_mm": json.dumps(mm), "loc_error_deg": json.dumps(deg)}


def run(env_id: str, episodes: int, seed: int, out: Path, baselines: list[str], video: bool,
        env_kwargs: dict | None = None, workers: int = 1, weights=None, find_table: bool = True) -> list[dict]:
    """Runs the episodes not yet in ``out/results.csv`` and returns all rows.

    ``env_kwargs`` go to ``gym.make`` (e.g. ``positioning_error``); the expert's uncertainty cube
    follows the env's ``positioning_error`` when one is given (it knows its locomotion's error).
    With ``workers`` > 1 the episodes run on that many Ray actors (:mod:`expert.parallel`); each
    row is written as its episode ends, so the file's order is the order of arrival. The rows are
    those of a run in this process (the episodes are repeatable), but for the timing columns
    (:data:`TIMING_COLUMNS`). ``weights``: the expert's ``SelectionWeights`` (None: the paper's;
    recorded in ``run_config.json`` when given). ``find_table``: see :class:`EpisodeRunner` (recorded
    in ``run_config.json``: a folder holds episodes of one setting).

    Raises:
        ValueError: ``video`` with ``workers`` > 1 (the video is of one process's first episode); env
            arguments the env rejects (:func:`check_env_kwargs`, before anything is written).
    """
    from expert.context import EpisodeLog
    from expert.parallel import run_jobs

    if video and workers > 1:
        raise ValueError("--video records in this process: use it with --workers 1")
    fields = ["baseline", "true_kind"] + [f.name for f in dataclasses.fields(EpisodeLog)] + list(REFEREE_COLUMNS)
    env_kwargs = {} if env_kwargs is None else env_kwargs
    check_env_kwargs(env_id, env_kwargs)
    out.mkdir(parents=True, exist_ok=True)
    config = {"env": env_id, "env_kwargs": env_kwargs, "find_table": bool(find_table)}
    if weights is not None:
        config["weights"] = dataclasses.asdict(weights)
    record_run(out / "run_config.json", config)
    path = out / "results.csv"
    check_columns(path, fields)
    rows = read_rows(path)
    done = {(r["baseline"], int(r["seed"])) for r in rows}
    jobs = [(b, s) for b in baselines for s in range(seed, seed + episodes) if (b, s) not in done]
    make = functools.partial(make_runner, env_id, env_kwargs, out if video else None, weights=weights,
                             find_table=find_table)
    new_file = not path.exists()
    with open(path, "a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        if new_file:
            writer.writeheader()
        for row in tqdm(run_jobs(make, jobs, workers), total=len(jobs), desc=f"{env_id} [{', '.join(baselines)}]",
                        unit="episode"):
            writer.writerow(row)
            f.flush()  # an interrupted run keeps every finished episode
            rows.append({k: str(v) for k, v in row.items()})
    return rows


def check_columns(path: Path, fields: list[str]) -> None:
    """Raises ValueError when ``path`` exists with other columns than ``fields`` (written by another
    version of the expert: its rows must not mix with these)."""
    if not path.exists():
        return
    with open(path, newline="") as f:
        header = next(csv.reader(f), [])
    if header != fields:
        raise ValueError(f"{path} has the columns of another version of the expert "
                         f"(missing {sorted(set(fields) - set(header))}, extra {sorted(set(header) - set(fields))}): "
                         "use another --out")


def make_runner(env_id: str, env_kwargs: dict, video_root: Path | None, baseline: str, *,
                weights=None, find_table: bool = True) -> EpisodeRunner:
    """The :class:`EpisodeRunner` of a baseline (the ``make`` of :func:`expert.parallel.run_jobs`;
    its video, if ``video_root``, goes to ``video_root/video_<baseline>``; ``weights``, ``find_table``: see
    :func:`run`)."""
    return EpisodeRunner(env_id, env_kwargs, baseline, video_root / f"video_{baseline}" if video_root else None,
                         weights, find_table)


def summarize(rows: list[dict], env_id: str, out: Path) -> dict:
    from expert.config import BASELINES

    def rate(sel: list[dict]) -> dict:
        n = len(sel)
        k = sum(r["success"] == "True" for r in sel)
        lo, hi = wilson(k, n)
        return {"episodes": n, "successes": k, "rate": k / n if n else 0.0, "ci95": [lo, hi]}

    summary: dict = {"env": env_id, "by_baseline": {}, "by_kind": {}}
    for b in sorted({r["baseline"] for r in rows}, key=lambda b: BASELINES.index(b)):
        sel = [r for r in rows if r["baseline"] == b]
        entry = rate(sel)
        def f(key: str, sel: list[dict] = sel) -> list[float]:
            return [float(r[key]) for r in sel]

        entry.update({
            "fall_rate": float(np.mean([r["fell"] == "True" for r in sel])),
            "mean_relocations": float(np.mean(f("relocations"))),
            "mean_planning_s": float(np.mean(f("planning_s"))),
            "mean_rank_bases_ms": 1000 * float(np.mean(f("rank_bases_s"))),
            "wall_over_sim": float(np.sum(f("wall_s")) / max(np.sum(f("sim_s")), 1e-9)),
            "failures": {k: sum(r["failure"] == k for r in sel) for k in sorted({r["failure"] for r in sel}) if k},
        })
        entry.update(phases_and_localization(sel))
        summary["by_baseline"][b] = entry
        summary["by_kind"][b] = {k: rate([r for r in sel if r["true_kind"] == k])
                                 for k in sorted({r["true_kind"] for r in sel})}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    lines = [f"# Expert on {env_id}", "",
             "| baseline | episodes | success | 95 % CI | falls | relocations | planning [s] | wall / sim |",
             "|---|---|---|---|---|---|---|---|"]
    for b, e in summary["by_baseline"].items():
        lines.append(f"| {b} | {e['episodes']} | {100 * e['rate']:.1f} % | {100 * e['ci95'][0]:.1f}-"
                     f"{100 * e['ci95'][1]:.1f} % | {100 * e['fall_rate']:.1f} % | {e['mean_relocations']:.2f} | "
                     f"{e['mean_planning_s']:.2f} | {e['wall_over_sim']:.2f} |")
    lines += ["", "| baseline | " + " | ".join(PHASES) + " [s simulated, mean per episode] | grasps | "
              "localization error at the grasps, median / max [mm], [deg] |", "|---" * (len(PHASES) + 3) + "|"]
    for b, e in summary["by_baseline"].items():
        loc = e["localization_at_grasp"]
        err = (f"{loc['mm_median']:.1f} / {loc['mm_max']:.1f} mm, {loc['deg_median']:.2f} / {loc['deg_max']:.2f} deg"
               if loc["grasps"] else "-")
        lines.append(f"| {b} | " + " | ".join(f"{e['mean_phase_sim_s'][p]:.1f}" for p in PHASES)
                     + f" | {loc['grasps']} | {err} |")
    lines += ["", "| baseline | object | episodes | success | 95 % CI |", "|---|---|---|---|---|"]
    for b, kinds in summary["by_kind"].items():
        for k, e in kinds.items():
            lines.append(f"| {b} | {k} | {e['episodes']} | {100 * e['rate']:.1f} % | "
                         f"{100 * e['ci95'][0]:.1f}-{100 * e['ci95'][1]:.1f} % |")
    (out / "table.md").write_text("\n".join(lines) + "\n")
    _plot(summary, out / "success_by_kind.png")
    return summary


def phases_and_localization(sel: list[dict]) -> dict:
    """Of a baseline's rows: the mean simulated time per phase (:data:`PHASES`, 0 where an episode
    had none) and the localization error at the grasps (:data:`REFEREE_COLUMNS`: count, median,
    max)."""
    phases = [json.loads(r.get("phase_sim_s") or "{}") for r in sel]
    mm = [v for r in sel for v in json.loads(r.get("loc_error_mm") or "[]")]
    deg = [v for r in sel for v in json.loads(r.get("loc_error_deg") or "[]")]
    loc = {"grasps": len(mm)}
    if mm:
        loc.update(mm_median=float(np.median(mm)), mm_max=float(np.max(mm)), deg_median=float(np.median(deg)),
                   deg_max=float(np.max(deg)))
    return {"mean_phase_sim_s": {p: float(np.mean([ph.get(p, 0.0) for ph in phases])) if phases else 0.0
                                 for p in PHASES},
            "localization_at_grasp": loc}


def _plot(summary: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    baselines = list(summary["by_kind"])
    kinds = sorted({k for v in summary["by_kind"].values() for k in v})
    width = 0.8 / max(len(baselines), 1)
    for i, b in enumerate(baselines):
        rates = [summary["by_kind"][b].get(k, {"rate": 0, "ci95": [0, 0]}) for k in kinds]
        x = np.arange(len(kinds)) + i * width
        y = [100 * r["rate"] for r in rates]
        # Clipped at 0: at a rate of 0 or 1 the interval's end can differ from it by a rounding error.
        err = [[max(0.0, 100 * (r["rate"] - r["ci95"][0])) for r in rates],
               [max(0.0, 100 * (r["ci95"][1] - r["rate"])) for r in rates]]
        ax.bar(x, y, width, yerr=err, capsize=3, label=b)
    ax.set_xticks(np.arange(len(kinds)) + 0.4 - width / 2, kinds)
    ax.set_ylabel("success [%]")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=8)
    ax.set_title(f"Expert on {summary['env']} (95 % Wilson intervals)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from expert.config import BASELINES

    ap = argparse.ArgumentParser(description="Run the scripted expert and write benchmark tables.")
    ap.add_argument("--env", default="TORO/GraspReposition-v0", choices=grasp_env_ids())
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("runs/eval"))
    ap.add_argument("--baseline", default="full", choices=[*BASELINES, "all"])
    ap.add_argument("--video", action="store_true", help="record the first episode of each baseline")
    ap.add_argument("--env-kwargs", type=json.loads, default={},
                    help='JSON dict for gym.make, e.g. \'{"positioning_error": 0.4}\' (the expert\'s cube follows it)')
    ap.add_argument("--workers", type=int, default=1,
                    help="episodes at a time: 1 in this process, N > 1 on N Ray actors (RAY_ADDRESS: a cluster)")
    ap.add_argument("--weights", type=Path, default=None,
                    help="grasp-selection weights file (JSON, expert.selection.SelectionWeights.save); "
                         "default: the paper's 0.7 capability + 0.3 closeness")
    ap.add_argument("--find-table", action=argparse.BooleanOptionalAction, default=True,
                    help="find the table by its AprilTag (default); --no-find-table: the oracle baseline, "
                         "the table's frame read from info['table']")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error("--episodes must be >= 1")
    if args.workers < 1:
        ap.error("--workers must be >= 1")
    if args.video and args.workers > 1:
        ap.error("--video records in this process: use it with --workers 1")
    baselines = list(BASELINES) if args.baseline == "all" else [args.baseline]
    from expert.selection import SelectionWeights

    try:  # the two arguments read here: a bad file or argument is a usage error that names it
        weights = None if args.weights is None else SelectionWeights.load(args.weights)
        check_env_kwargs(args.env, args.env_kwargs)
    except ValueError as err:
        ap.error(str(err))
    rows = run(args.env, args.episodes, args.seed, args.out, baselines, args.video, args.env_kwargs, args.workers,
               weights, args.find_table)
    # The tables cover every episode of the folder (one configuration, see run_config.json), so a
    # baseline run later into the same folder joins the earlier ones instead of replacing them.
    summarize(rows, args.env, args.out)
    print((args.out / "table.md").read_text())
    print(f"wrote {args.out / 'results.csv'}, summary.json, table.md, success_by_kind.png")


if __name__ == "__main__":
    main()
