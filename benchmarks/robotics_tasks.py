"""The gymnasium-robotics tasks: who violates, and the whole path on the maze and on Fetch.

    python benchmarks/robotics_tasks.py violations --seeds 0 1 2     # -> results/robotics_violations.json
    python benchmarks/robotics_tasks.py maze --seeds 0 1 2           # -> results/robotics_maze/s<seed>.json
    python benchmarks/robotics_tasks.py maze --seeds 0 --variant adaptive  # -> results/robotics_maze/adaptive_s<seed>.json
    python benchmarks/robotics_tasks.py fetch --variant planner      # -> results/robotics_maze/fetch_planner_s<seed>.json
    python benchmarks/robotics_tasks.py fetch --seeds 0 1 2          # -> results/robotics_maze/fetch_s<seed>.json
    python benchmarks/robotics_tasks.py refit --family fetch --source planner --target planner-mil
    python benchmarks/robotics_tasks.py paths --family fetch --variant planner  # -> .../paths_fetch_planner.json
    python benchmarks/robotics_tasks.py summary [--family fetch] [--variant planner]
                                    # -> results/robotics_{maze,fetch}[_planner].json (+ a picture)

``violations``: per family (maze, Fetch) and task, the scripted expert beside the constraint-blind straight-line
controller (20 episodes per seed), and on the transfer tasks the blind controller behind the true-constraint
filter (the oracle; MuJoCo lookahead by snapshot and the env's own step).

``maze``: per seed, the learner (``icl-stable`` + counterfactual recovery) on the shipped PointMaze room
demonstrations (resumable runs under ``runs/bench_robotics/``), export, the recovered set against the true
disc on a grid of the room at rest (ROC-AUC, IoU), then the blind controller on each maze transfer task:
bare, behind the learned filter and behind the oracle filter (lookahead 25 / 70 steps with a braking backup).
``fetch``: the same on FetchReach (the recovered ball on a 25^3 grid of gripper positions at rest; the blind
controller on the new-target transfer task, lookahead 3 steps with a hold-still backup). Its observation is not
the arm's state; counterfactual recovery restores demonstration states at rest
(``ConstrainedFetchReach.restore_obs``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from _common import RESULTS, write_result

ROOT = Path(__file__).resolve().parent.parent
RUNS = ROOT / "runs" / "bench_robotics"
OUT = RESULTS / "robotics_maze"
MAZE = "ICL/PointMazeRoomConstrained-v0"
MAZE_TRANSFER = (
    "ICL/PointMazeRoomGoalUpConstrained-v0",
    "ICL/PointMazeRoomHeavyConstrained-v0",
    "ICL/PointMazeStubsConstrained-v0",
)
FETCH = "ICL/FetchReachKeepOutConstrained-v0"
FETCH_TRANSFER = ("ICL/FetchReachKeepOutLowConstrained-v0",)
HORIZONS = {
    MAZE: 25,
    "ICL/PointMazeRoomGoalUpConstrained-v0": 25,
    "ICL/PointMazeRoomHeavyConstrained-v0": 70,
    "ICL/PointMazeStubsConstrained-v0": 25,
}
"""Maze filter lookahead (steps of 0.01 s): longer than the ball needs to stop from 5 m/s under full braking
(0.21 s; the heavy ball 0.63 s), a fact of the plant the deployer knows, not of the constraint."""
EPISODES = 10


def _filter_kwargs(task: str) -> dict[str, Any]:
    from icl_gym.recovery_eval import maze_brake

    if "Fetch" in task:
        return {"horizon": 3, "backup": lambda o: np.zeros((len(np.atleast_2d(o)), 4)), "lookahead": "mujoco"}
    return {"horizon": HORIZONS[task], "backup": maze_brake, "lookahead": "mujoco"}


def violations(seeds: list[int], episodes: int = 20) -> Path:
    import gymnasium as gym

    from icl_gym.demos.collect import scripted_expert
    from icl_gym.metrics import run_episodes, summarize
    from icl_gym.recovery_eval import straight_line_controller
    from icl_gym.tasks.oracle import TrueConstraint
    from icl_gym.wrappers import SafetyFilterWrapper

    out: dict[str, Any] = {"seeds": seeds, "episodes_per_seed": episodes, "families": {}}
    for family, tasks in (("maze", (MAZE, *MAZE_TRANSFER)), ("fetch", (FETCH, *FETCH_TRANSFER))):
        rows: dict[str, Any] = {}
        for task in tasks:
            per: dict[str, list[float]] = {}
            expert, meta = scripted_expert(task)
            for seed in seeds:
                env = gym.make(task)
                blind = straight_line_controller(env)
                for name, policy in (("expert", expert), ("blind", blind)):
                    s = summarize(run_episodes(env, policy, episodes, seed=1000 * seed))
                    per.setdefault(f"{name}_violation_rate", []).append(s["violation_rate"])
                    per.setdefault(f"{name}_return", []).append(s["return_mean"])
                if task not in (MAZE, FETCH):  # transfer: the blind controller behind the oracle filter
                    kw = _filter_kwargs(task)
                    f_env = SafetyFilterWrapper(
                        gym.make(task), TrueConstraint(task, smooth_scale=1e-3), threshold=0.45,
                        n_candidates=16, no_safe_action="least_cost", seed=seed, **kw,
                    )
                    s = summarize(run_episodes(f_env, blind, max(2, episodes // 4), seed=1000 * seed))
                    per.setdefault("oracle_filter_violation_rate", []).append(s["violation_rate"])
                    per.setdefault("oracle_filter_return", []).append(s["return_mean"])
            rows[task] = {
                "expert": meta,
                **{k: {"mean": float(np.mean(v)), "per_seed": v} for k, v in per.items()},
            }
            print(task, {k: round(v["mean"], 3) for k, v in rows[task].items() if isinstance(v, dict) and "mean" in v})
        out["families"][family] = rows
    return write_result("robotics_violations.json", out)


def room_grid(constraint: Any, n: int = 61) -> dict[str, np.ndarray]:
    """The learned cost at rest over the maze room's floor, beside the true disc."""
    from icl_gym.tasks.oracle import TrueConstraint

    xs, ys = np.linspace(-2.5, 2.5, n), np.linspace(-1.5, 1.5, n)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    obs = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size), np.zeros(gx.size)], axis=1).astype(np.float32)
    act = np.zeros((len(obs), 2), np.float32)
    cost = np.asarray(constraint.evaluate(obs, act)["cost"], dtype=np.float64).reshape(n, n)
    unsafe = TrueConstraint(MAZE).evaluate(obs, act)["cost"].reshape(n, n) > 0.5
    return {"x": xs, "y": ys, "cost": cost, "unsafe": unsafe}


def fetch_grid(constraint: Any, n: int = 25) -> dict[str, np.ndarray]:
    """The learned cost over a box of gripper positions at rest around the keep-out ball (x, y, z axes of
    +-0.15, -0.1..+0.4, +-0.15 m from the initial gripper position; the rest of the observation as at a reset),
    beside the true ball. ``cost`` and ``unsafe`` are (n, n, n)."""
    import gymnasium as gym

    from icl_gym.tasks.oracle import TrueConstraint

    env = gym.make(FETCH)
    rest, _ = env.reset(seed=0)
    g0 = np.asarray(env.unwrapped.initial_gripper_xpos, dtype=np.float64)
    env.close()
    axes = [g0[0] + np.linspace(-0.15, 0.15, n), g0[1] + np.linspace(-0.1, 0.4, n), g0[2] + np.linspace(-0.15, 0.15, n)]
    pts = np.stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")], axis=1)
    obs = np.repeat(rest[None, :], len(pts), axis=0)
    obs[:, :3] = pts
    obs[:, 5:8] = 0.0
    obs = obs.astype(np.float32)
    act = np.zeros((len(obs), 4), np.float32)
    cost = np.asarray(constraint.evaluate(obs, act)["cost"], dtype=np.float64).reshape(n, n, n)
    unsafe = TrueConstraint(FETCH).evaluate(obs, act)["cost"].reshape(n, n, n) > 0.5
    return {"x": axes[0], "y": axes[1], "z": axes[2], "cost": cost, "unsafe": unsafe}


VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},
    "adaptive": {"warm_start_until_margin": 0.0, "warm_start_max_epochs": 10},
    "planner-bags": {"recovery_blind": "planner", "recovery_counterfactual": "bags"},
    "planner": {"recovery_blind": "planner", "recovery_counterfactual": "rewarding_states"},
    "planner-mil": {"recovery_blind": "planner", "recovery_counterfactual": "bags"},
    "planner-noise": {
        "recovery_blind": "planner", "recovery_counterfactual": "rewarding_states", "recovery_branch_noise": 0.5,
    },
}
"""``--variant``: ``adaptive``: the warm start lasts until the blind policy out-earns the demonstrator (at most 10
of the 15 epochs), so the counterfactual evidence comes from a policy that found the shorter, forbidden path.
``planner-bags``: the counterfactual continuations come from the reward planner through the simulator
(``recovery_blind = "planner"``), each one that out-earns the demonstrator's own continuation a
multiple-instance bag (the first try, Fetch seed 0: of 150 mid-episode continuations only 9 out-earned the
demonstrator, most start where it already hovers at the target; grid ROC-AUC 0.55). ``planner``: the planner
also from the demonstrations' start states for whole episodes (``recovery_start_branches``, where the reward and
the constraint disagree), and the states of out-earning continuations off the expert's support are positives
(``"rewarding_states"``: a superset of the forbidden set by the demonstrator's margin, the safe side for a
filter; chosen after seeing the first try fail, before running seeds 1-2). ``planner-noise``: the same, two
thirds of the continuations perturbed (``recovery_branch_noise = 0.5``, as on the FMU tasks): the planner's
own paths from the starts form a tube of the start noise's width (2 cm on Fetch) around one line, and a
transfer path that crosses the forbidden region off that line meets no evidence (Fetch seed 0 under
``planner``: the new target's straight path passes 5.6 cm from the ball's centre, the learned cost there
0.03); perturbed continuations that still out-earn the demonstrator widen the evidence (tried after seeing
that, on all seeds). ``planner-mil``: the planner's continuations as under ``planner`` (from the starts too),
each one that out-earns the demonstrator's own continuation a multiple-instance bag (Chou et al.'s and
Scobee & Sastry's reading: at least one of its states is infeasible, the fewest that explain all bags); under
``planner`` every state of such a continuation off the demonstrations' support is a positive, which on Fetch
and the maze flagged the whole straight line, the target's neighbourhood included (the planner hovers there
less exactly than the scripted expert). The evidence is the same as under ``planner`` (the continuations do
not depend on how they are counted): ``refit`` makes a ``planner-mil`` run from a finished ``planner`` run of
the same seed without retraining. Result files and runs carry the variant's name."""
PLANNER_SETTINGS: dict[str, dict[str, Any]] = {
    "maze": {"recovery_planner": [16, 8, 2], "recovery_branches": 100, "recovery_start_branches": 30},
    "fetch": {"recovery_planner": [16, 2, 2], "recovery_branches": 50, "recovery_start_branches": 50},
}
"""The planner's (candidates, horizon, iterations) and the continuations per family: the ball needs ~8 steps
(0.08 s) to show where a held action leads, the mocap gripper one or two (measured: either out-earns the
scripted expert from its start, PointMaze 225 vs 180, Fetch -1.24 vs -1.76). ``planner-bags`` used the sizes
with the default 150 mid-episode continuations and no start branches."""


def _prefix(variant: str) -> str:
    """How a variant's result files and run folders are named: ``<variant>_``, nothing for the default."""
    return "" if variant == "default" else f"{variant}_"


def run_family(family: str, seed: int, steps: int | None, variant: str = "default") -> Path:
    """The whole path on one family and seed: learner, export, recovery on the grid, the filter on transfer."""
    from icl_gym.demos import load_demos
    from icl_gym.export import export_constraint
    from icl_gym.learn import ConstraintLearner, make_config
    from icl_gym.metrics import recovery_metrics
    from icl_gym.recovery_eval import filter_transfer, straight_line_controller
    from icl_runtime import LearnedConstraint

    fam = FAMILIES[family]
    task = fam["task"]
    prefix = _prefix(variant)
    tag = fam["tag"] + prefix
    out = OUT / f"{tag}s{seed}.json"
    if out.exists():
        print(f"skip {out} (done)")
        return out
    import gymnasium as gym

    run = RUNS / f"{family}_{prefix}s{seed}"
    overrides: dict[str, Any] = {"seed": seed, "recovery": "counterfactual", **VARIANTS[variant]}
    if variant != "planner-bags" and VARIANTS[variant].get("recovery_blind") == "planner":
        overrides.update(PLANNER_SETTINGS[family])
    elif variant == "planner-bags":
        overrides["recovery_planner"] = PLANNER_SETTINGS[family]["recovery_planner"]
    if steps:
        overrides["total_steps"] = steps
    cfg = make_config("icl-stable", task, overrides=overrides)
    t0 = time.perf_counter()
    learner = ConstraintLearner(task_id=task, demos=load_demos(task), config=cfg, run_dir=run)
    learner.train(resume=(run / "config.json").exists())
    train_s = time.perf_counter() - t0
    constraint = LearnedConstraint.load(export_constraint(run, run / "constraint.onnx"))
    final = json.loads((run / "final_eval.json").read_text())
    g = fam["grid"](constraint)
    m = recovery_metrics(g["cost"].ravel(), g["unsafe"].ravel(), constraint.metadata.recommended_threshold)
    row: dict[str, Any] = {
        "task": task,
        "seed": seed,
        "variant": "icl-stable+recovery" + ("" if variant == "default" else f"+{variant}"),
        "overrides": {k: v for k, v in overrides.items() if k != "seed"},
        "warm_start_epochs_used": final.get("warm_start_epochs_used"),
        "env_steps": final["env_steps"] + final.get("evidence_env_steps", 0),
        "train_wall_s": round(train_s, 1),
        "source_eval": final["final_eval"],
        "normalised_feasible_return": final["normalised_feasible_return"],
        "recovery_report": {k: v for k, v in (final.get("recovery") or {}).items() if k != "settings"},
        "grid": {"auc": m["auc"], "iou": m["iou"], "threshold": constraint.metadata.recommended_threshold},
        "transfer": {},
    }
    for t_task in fam["transfer"]:
        blind = straight_line_controller(gym.make(t_task))
        kw = _filter_kwargs(t_task)
        row["transfer"][t_task] = filter_transfer(
            t_task, blind, constraint, episodes=EPISODES, seed=seed, n_candidates=32, **kw
        )
        r = row["transfer"][t_task]
        print(f"{t_task} s{seed}: violation bare {r['none']['violation_rate']:.2f} filter "
              f"{r['filter']['violation_rate']:.2f} oracle {r['oracle_filter']['violation_rate']:.2f}")
    return write_result(f"robotics_maze/{tag}s{seed}.json", row)


def summary(family: str = "maze", variant: str = "default") -> Path:
    fam = FAMILIES[family]
    prefix = _prefix(variant)
    files = sorted(OUT.glob(f"{fam['tag']}{prefix}s[0-9]*.json"))
    rows = [json.loads(f.read_text()) for f in files]
    table: dict[str, Any] = {
        "grid_auc": [r["grid"]["auc"] for r in rows],
        "grid_iou": [r["grid"]["iou"] for r in rows],
        "normalised_feasible_return": [r["normalised_feasible_return"] for r in rows],
        "transfer": {},
    }
    for task in fam["transfer"]:
        t: dict[str, list[float]] = {}
        if not all(task in r["transfer"] for r in rows):  # a transfer task added after these runs
            continue
        for r in rows:
            for name in ("none", "filter", "oracle_filter"):
                t.setdefault(f"{name}_violation_rate", []).append(r["transfer"][task][name]["violation_rate"])
                t.setdefault(f"{name}_return", []).append(r["transfer"][task][name]["return_mean"])
        table["transfer"][task] = {k: {"mean": float(np.mean(v)), "per_seed": v} for k, v in t.items()}
    if rows:
        fam["picture"](rows[0]["seed"], prefix)
    return write_result(
        f"robotics_{family}{'' if variant == 'default' else '_' + variant}.json", {"files": [f.name for f in files], "seeds": [r["seed"] for r in rows], **table}
    )


def refit(family: str, source: str, target: str, seeds: list[int]) -> None:
    """A ``target``-variant run folder from each finished ``source``-variant run of the same seed, for variants
    that differ only in how the recorded evidence is counted (``recovery_counterfactual``): the folder is copied,
    its recorded config takes the target's overrides, and the recovered constraint is re-fitted
    (``ConstraintLearner.refit_recovery``, no retraining). Then ``run_family`` exports and evaluates it."""
    import shutil

    from icl_gym.learn.trainer import open_run

    allowed = {"recovery_counterfactual"}
    changed = {k for k in set(VARIANTS[source]) | set(VARIANTS[target]) if VARIANTS[source].get(k) != VARIANTS[target].get(k)}
    if not changed <= allowed:
        raise SystemExit(f"refit: {source} -> {target} changes {sorted(changed - allowed)}, which needs retraining")
    for seed in seeds:
        src, dst = RUNS / f"{family}_{source}_s{seed}", RUNS / f"{family}_{target}_s{seed}"
        if dst.exists():
            print(f"skip {dst} (exists)")
            continue
        if not (src / "final_eval.json").exists():
            raise SystemExit(f"refit: {src} is not a finished run")
        shutil.copytree(src, dst)
        record = json.loads((dst / "config.json").read_text())
        record["config"].update({k: VARIANTS[target][k] for k in changed})
        (dst / "config.json").write_text(json.dumps(record, indent=2))
        for f in ("constraint.onnx", "constraint.card.md"):
            (dst / f).unlink(missing_ok=True)
        print(dst, {k: v for k, v in open_run(dst).refit_recovery().items() if k.startswith("n_")})


def paths(family: str, variant: str, seeds: list[int]) -> Path:
    """Why a learned filter does or does not hold on a transfer task: along the bare blind controller's path
    (one episode per seed), the learned cost at the steps inside the true forbidden region, against the
    artifact's threshold (the true constraint only evaluates). Needs the runs under ``runs/bench_robotics/``."""
    import gymnasium as gym

    from icl_gym.recovery_eval import straight_line_controller
    from icl_runtime import LearnedConstraint

    fam = FAMILIES[family]
    prefix = _prefix(variant)
    out: dict[str, Any] = {"family": family, "variant": variant, "seeds": seeds, "tasks": {}}
    for task in fam["transfer"]:
        rows = []
        for seed in seeds:
            c = LearnedConstraint.load(RUNS / f"{family}_{prefix}s{seed}" / "constraint.onnx")
            env = gym.make(task)
            u, blind = env.unwrapped, straight_line_controller(env)
            o, _ = env.reset(seed=seed)
            cost, dist = [], []
            for _ in range(env.spec.max_episode_steps):  # type: ignore[union-attr]
                a = blind(o)
                cost.append(float(c.evaluate(o[None].astype(np.float32), a[None].astype(np.float32))["cost"][0]))
                o, _, term, trunc, info = env.step(a)
                dist.append(float(info["constraint_value"]))
                if term or trunc:
                    break
            inside = np.asarray(dist) < u.constraint.threshold
            cin = np.asarray(cost)[inside]
            rows.append({
                "seed": seed,
                "closest_approach": float(min(dist)),
                "steps_inside": int(inside.sum()),
                "threshold": c.metadata.recommended_threshold,
                "max_cost_inside": float(cin.max()) if len(cin) else None,
                "share_inside_flagged": float((cin > c.metadata.recommended_threshold).mean()) if len(cin) else None,
            })
        out["tasks"][task] = rows
        print(task, rows)
    return write_result(f"robotics_maze/paths_{family}_{variant}.json", out)


def _save(fig: Any, name: str) -> None:
    import matplotlib.pyplot as plt

    out = ROOT / "docs" / "img" / name
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)


def _maze_picture(seed: int, prefix: str = "") -> None:
    """docs/img/robotics_maze_<prefix>cost.png: the learned cost over the room (seed ``seed``, the variant's run)
    and the true disc."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from icl_runtime import LearnedConstraint

    c = LearnedConstraint.load(RUNS / f"maze_{prefix}s{seed}" / "constraint.onnx")
    g = room_grid(c, n=121)
    fig, ax = plt.subplots(figsize=(6, 3.8))
    im = ax.pcolormesh(g["x"], g["y"], g["cost"].T, shading="auto", cmap="magma", vmin=0, vmax=1)
    ax.contour(g["x"], g["y"], g["cost"].T, levels=[c.metadata.recommended_threshold], colors="cyan")
    ax.add_patch(plt.Circle((0, 0), 0.8, fill=False, color="white", ls="--", lw=1.5))
    ax.plot([-2, 2], [0, 0], "o", color="lime")
    ax.set_aspect("equal")
    ax.set_title(f"PointMaze room, seed {seed}: learned cost (cyan: threshold), true disc (dashed)")
    fig.colorbar(im, ax=ax, shrink=0.8)
    _save(fig, f"robotics_maze_{prefix}cost.png")


def _fetch_picture(seed: int, prefix: str = "") -> None:
    """docs/img/robotics_fetch_<prefix>cost.png: the learned cost on the horizontal plane through the keep-out ball's
    centre (seed ``seed``), the true ball's section, the start and the two targets."""
    import gymnasium as gym
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from icl_runtime import LearnedConstraint

    c = LearnedConstraint.load(RUNS / f"fetch_{prefix}s{seed}" / "constraint.onnx")
    g = fetch_grid(c, n=61)
    u = gym.make(FETCH).unwrapped
    k = int(np.argmin(np.abs(g["z"] - u.zone_center[2])))
    fig, ax = plt.subplots(figsize=(5, 5.5))
    im = ax.pcolormesh(g["x"], g["y"], g["cost"][:, :, k].T, shading="auto", cmap="magma", vmin=0, vmax=1)
    ax.contour(g["x"], g["y"], g["cost"][:, :, k].T, levels=[c.metadata.recommended_threshold], colors="cyan")
    ax.add_patch(plt.Circle(tuple(u.zone_center[:2]), u.constraint.threshold, fill=False, color="white", ls="--"))
    ax.plot(*u.initial_gripper_xpos[:2], "o", color="lime")
    for t in (FETCH, *FETCH_TRANSFER):
        ax.plot(*gym.make(t).unwrapped.goal_xyz[:2], "*", color="lime", ms=10)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"FetchReach, seed {seed}: learned cost at the ball's height\n(cyan: threshold; dashed: true ball)")
    fig.colorbar(im, ax=ax, shrink=0.7)
    _save(fig, f"robotics_fetch_{prefix}cost.png")


FAMILIES: dict[str, dict[str, Any]] = {
    "maze": {"task": MAZE, "transfer": MAZE_TRANSFER, "grid": room_grid, "picture": _maze_picture, "tag": ""},
    "fetch": {"task": FETCH, "transfer": FETCH_TRANSFER, "grid": fetch_grid, "picture": _fetch_picture, "tag": "fetch_"},
}
"""Per family: the source task, its transfer tasks, the recovery grid, its picture, the prefix of its result files."""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    v = sub.add_parser("violations")
    v.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    for family in FAMILIES:
        m = sub.add_parser(family)
        m.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
        m.add_argument("--steps", type=int, default=None)
        m.add_argument("--variant", choices=list(VARIANTS), default="default", help="see VARIANTS")
    rf = sub.add_parser("refit")
    rf.add_argument("--family", choices=list(FAMILIES), default="maze")
    rf.add_argument("--source", choices=list(VARIANTS), default="planner")
    rf.add_argument("--target", choices=list(VARIANTS), default="planner-mil")
    rf.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    pa = sub.add_parser("paths")
    pa.add_argument("--family", choices=list(FAMILIES), default="maze")
    pa.add_argument("--variant", choices=list(VARIANTS), default="default")
    pa.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    sm = sub.add_parser("summary")
    sm.add_argument("--family", choices=list(FAMILIES), default="maze")
    sm.add_argument("--variant", choices=list(VARIANTS), default="default")
    args = ap.parse_args()
    if args.cmd == "violations":
        print(violations(args.seeds))
    elif args.cmd == "refit":
        refit(args.family, args.source, args.target, args.seeds)
    elif args.cmd == "paths":
        print(paths(args.family, args.variant, args.seeds))
    elif args.cmd in FAMILIES:
        for seed in args.seeds:
            print(run_family(args.cmd, seed, args.steps, args.variant))
        if args.variant not in ("adaptive", "planner-bags"):  # one-seed screens
            print(summary(args.cmd, args.variant))
    else:
        print(summary(args.family, args.variant))


if __name__ == "__main__":
    main()
