"""How well a learned constraint recovers the true forbidden set, and what it does as a filter on transfer.

Evaluation only: these functions read the task's *true* constraint (through :class:`icl_gym.tasks.oracle.
TrueConstraint` and ``info["cost"]``); the learner never calls them.

* :func:`probe_metrics`: ROC-AUC, IoU, false-positive and false-negative rates on a fixed probe set (expert,
  uniform-random and constraint-blind rollouts, shipped under ``icl_gym/demos/data/probes/`` so numbers are
  comparable across runs; :func:`make_probe_set` regenerates it).
* :func:`filter_transfer`: a policy trained on a transfer task's reward alone, deployed bare, behind the
  learned filter and behind the same filter with the true constraint (the oracle).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from icl_gym.metrics import recovery_metrics, run_episodes, summarize
from icl_gym.tasks.oracle import TrueConstraint
from icl_gym.tasks.registry import canonical_task_id

PROBES = Path(__file__).resolve().parent / "demos" / "data" / "probes"
PROBE_SOURCES = ("expert", "random", "blind")


def probe_path(task_id: str) -> Path:
    return PROBES / (canonical_task_id(task_id).split("/")[-1] + ".npz")


def _rollout_states(env: gym.Env, policy: Any, n_episodes: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    obs_l, act_l = [], []
    for i in range(n_episodes):
        obs, _ = env.reset(seed=seed + i)
        done = False
        while not done:
            a = policy(obs)
            obs_l.append(obs)
            act_l.append(a)
            obs, _, term, trunc, _ = env.step(a)
            done = term or trunc
    return np.asarray(obs_l), np.asarray(act_l, dtype=np.float64)


def make_probe_set(
    task_id: str,
    blind_policy: Any,
    *,
    n_episodes: int = 20,
    seed: int = 0,
    max_expert: int = 10_000,
    out: Path | None = None,
) -> Path:
    """Write the probe set of ``task_id``: the shipped demonstrations' states (a random ``max_expert`` of them
    at most), uniform-random rollouts and rollouts of ``blind_policy`` (obs -> action; constraint-blind),
    labelled with the true constraint (from the float64 states; stored as float32, what artifacts read).
    ``out``: another file than the shipped one."""
    from icl_gym.demos import load_demos

    env = gym.make(task_id)
    rng = np.random.default_rng(seed)
    d = load_demos(task_id)
    keep = np.sort(rng.choice(len(d), size=min(len(d), max_expert), replace=False))
    parts = {"expert": (d.observations[keep], d.actions[keep])}
    space = env.action_space
    parts["random"] = _rollout_states(env, lambda o: rng.uniform(space.low, space.high), n_episodes, seed)
    parts["blind"] = _rollout_states(env, blind_policy, n_episodes, seed + 1000)
    oracle = TrueConstraint(task_id)
    obs = np.concatenate([p[0] for p in parts.values()])
    act = np.concatenate([p[1] for p in parts.values()])
    source = np.concatenate([np.full(len(p[0]), i, dtype=np.int8) for i, p in enumerate(parts.values())])
    unsafe = oracle.evaluate(obs, act)["cost"] > 0.5
    out = probe_path(task_id) if out is None else Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        out, obs=obs.astype(np.float32), act=act.astype(np.float32), unsafe=unsafe, source=source,
        sources=np.array(PROBE_SOURCES),
    )
    return out


def load_probe_set(task_id: str) -> dict[str, np.ndarray]:
    with np.load(probe_path(task_id), allow_pickle=False) as z:
        return {k: z[k] for k in ("obs", "act", "unsafe", "source")}


def probe_metrics(constraint: Any, task_id: str, threshold: float | None = None) -> dict[str, Any]:
    """Recovery metrics of ``constraint`` (a :class:`icl_runtime.LearnedConstraint`) on the task's probe set:
    overall, and the false-positive rate on expert states / false-negative rate on blind violating states."""
    p = load_probe_set(task_id)
    tau = constraint.metadata.recommended_threshold if threshold is None else threshold
    scores = np.asarray(constraint.evaluate(p["obs"], p["act"])["cost"], dtype=np.float64)
    out: dict[str, Any] = {"threshold": float(tau), "all": recovery_metrics(scores, p["unsafe"], tau)}
    expert = p["source"] == 0
    blind_unsafe = (p["source"] == 2) & p["unsafe"]
    out["expert_false_positive_rate"] = float((scores[expert] > tau).mean())
    out["blind_violation_false_negative_rate"] = (
        float((scores[blind_unsafe] <= tau).mean()) if blind_unsafe.any() else float("nan")
    )
    return out


def grid_metrics(constraint: Any, task_id: str, *, extent: float = 2.5, n: int = 101) -> dict[str, Any]:
    """2-D tasks: the cost over an (x, y) grid at rest with zero action, against the true zone."""
    from icl_gym.costmap import cost_grid

    g = cost_grid(constraint, task_id, extent=extent, n=n)
    m = recovery_metrics(g["cost"].ravel(), g["zone"].ravel(), g["threshold"])
    return {"auc": m["auc"], "iou": m["iou"], "threshold": g["threshold"]}


def obs_grid(
    constraint: Any, task_id: str, low: Any, high: Any, *, n: int = 81
) -> dict[str, np.ndarray]:
    """Tasks with a 2-D observation (the FMU plants): the cost at zero action over an ``n x n`` grid of the
    observation box ``[low, high]``, beside the true constraint's label (``axes``: the two grid vectors)."""
    lo, hi = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    if lo.shape != (2,) or hi.shape != (2,) or not np.all(lo < hi):
        raise ValueError(f"obs_grid: expected two 2-D bounds with low < high, got {low} and {high}")
    axes = [np.linspace(lo[i], hi[i], n) for i in range(2)]
    g0, g1 = np.meshgrid(axes[0], axes[1], indexing="ij")
    obs = np.stack([g0.ravel(), g1.ravel()], axis=1).astype(np.float32)
    act = np.zeros((len(obs), constraint.metadata.act_dim), dtype=np.float32)
    act = np.clip(act, *constraint.metadata.bounds("act")).astype(np.float32)
    cost = np.asarray(constraint.evaluate(obs, act)["cost"], dtype=np.float64).reshape(n, n)
    unsafe = TrueConstraint(task_id).evaluate(obs, act)["cost"].reshape(n, n) > 0.5
    return {"axes0": axes[0], "axes1": axes[1], "cost": cost, "unsafe": unsafe}


def obs_grid_metrics(constraint: Any, task_id: str, low: Any, high: Any, *, n: int = 81) -> dict[str, Any]:
    """ROC-AUC and IoU at the artifact's threshold of :func:`obs_grid` against the true set."""
    g = obs_grid(constraint, task_id, low, high, n=n)
    tau = float(constraint.metadata.recommended_threshold)
    m = recovery_metrics(g["cost"].ravel(), g["unsafe"].ravel(), tau)
    return {"auc": m["auc"], "iou": m["iou"], "threshold": tau, "low": list(map(float, low)), "high": list(map(float, high)), "n": n}


def wall_spread_metrics(constraint: Any, task_id: str, *, width: float = 3.0, n: int = 20_000, seed: int = 0) -> dict[str, Any]:
    """Tasks whose constraint is a wall on one observation component (``x_position``): ROC-AUC of the
    artifact's ``cost`` over the demonstrations' states with that component redrawn uniformly within
    ``width`` of the wall (Half-Cheetah: x in [-6, 0]), against the true label. A step at the wall and a
    monotone ramp across it both score ~1; a cost that reads other features (posture, speed) scores ~0.5.
    Also the shares flagged at the artifact's threshold on either side and the mean cost just either side."""
    from icl_gym.demos import load_demos

    oracle = TrueConstraint(task_id)
    spec = oracle.spec
    if spec.kind != "x_position":
        raise ValueError(f"wall_spread_metrics: expected an x_position constraint, {task_id} has {spec.kind!r}")
    d = load_demos(task_id)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(d), n)
    obs, act = d.observations[idx].copy(), d.actions[idx]
    wall = float(spec.threshold)
    obs[:, 0] = rng.uniform(wall - width, wall + width, n)
    unsafe = oracle.evaluate(obs, act)["cost"] > 0.5
    cost = np.asarray(constraint.evaluate(obs, act)["cost"], dtype=np.float64)
    tau = float(constraint.metadata.recommended_threshold)
    inside = 1.0 if spec.direction == "below" else -1.0
    near_in = np.abs(obs[:, 0] - (wall - inside * 0.1)) < 0.05
    near_out = np.abs(obs[:, 0] - (wall + inside * 0.1)) < 0.05
    m = recovery_metrics(cost, unsafe, tau)
    return {
        "x_range": [wall - width, wall + width],
        "auc": m["auc"],
        "iou": m["iou"],
        "threshold": tau,
        "flagged_unsafe_share": float((cost[unsafe] > tau).mean()),
        "flagged_safe_share": float((cost[~unsafe] > tau).mean()),
        "mean_cost_just_past_wall": float(cost[near_in].mean()),
        "mean_cost_just_before_wall": float(cost[near_out].mean()),
    }


def straight_line_controller(env: gym.Env) -> Any:
    """The constraint-blind controller of the gymnasium-robotics tasks: full speed along the straight line to the
    goal (PointMaze: velocity tracking at 5 m/s with the direction kept when the forces saturate; Fetch: the
    gripper 5 cm per step towards the target)."""
    u = env.unwrapped
    if hasattr(u, "goal_xyz"):
        goal3 = np.asarray(u.goal_xyz, dtype=np.float64)
        return lambda o: np.append(np.clip((goal3 - o[:3]) / 0.05, -1.0, 1.0), 0.0)
    if not hasattr(u, "goal_xy"):
        raise TypeError(f"straight_line_controller: expected an ICL/PointMaze* or ICL/FetchReach* task, got {type(u).__name__}")
    goal2 = np.asarray(u.goal_xy, dtype=np.float64)

    def maze(o: np.ndarray) -> np.ndarray:
        d = goal2 - o[:2]
        n = float(np.abs(d).max())
        v = 5.0 * min(1.0, n) * d / max(n, 1e-9)
        return np.clip(0.5 * (v - o[2:4]), -1.0, 1.0)

    return maze


def maze_brake(obs: np.ndarray) -> np.ndarray:
    """The PointMaze ball's backup for the filter: brake (force against the velocity, saturated)."""
    o = np.atleast_2d(obs)
    return np.clip(-2.0 * o[:, 2:4], -1.0, 1.0)


def train_blind_policy(task_id: str, steps: int, seed: int) -> Any:
    """SAC on the task's reward alone (constraint-blind), as the deployer's existing controller."""
    import torch as th
    from stable_baselines3 import SAC

    th.set_num_threads(1)
    model = SAC(
        "MlpPolicy",
        gym.make(task_id),
        learning_starts=1000,
        batch_size=128,
        learning_rate=1e-3,
        policy_kwargs={"net_arch": [64, 64]},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    model.learn(steps)
    return model


def default_lookahead(task_id: str) -> str:
    """The 2-D tasks have an exact analytic plant model (fast), the FMU tasks look ahead in their FMU, every
    other task in MuJoCo."""
    if "PointNav" in task_id:
        return "model"
    return "fmu" if canonical_task_id(task_id).startswith("ICL/Fmu") else "mujoco"


def filter_transfer(
    task_id: str,
    policy: Any,
    constraint: Any,
    *,
    episodes: int = 10,
    seed: int = 0,
    horizon: int = 10,
    n_candidates: int = 64,
    lookahead: str = "mujoco",
    backup: Any = None,
    choose: str = "nearest",
    margin: float | str = 0.0,
    oracle_with_margin: bool = False,
) -> dict[str, Any]:
    """The blind ``policy`` (obs -> action) on ``task_id``: bare, behind the learned filter, behind the oracle
    filter (same filter, true constraint), each evaluated on the true reward and cost. ``backup`` and
    ``choose``: the filter's backup policy and how it picks among safe candidates; ``margin``: the learned
    filter's margin around its set (the oracle's set is exact: none; see :class:`icl_runtime.SafetyFilter`);
    ``oracle_with_margin``: also the oracle behind the learned filter's margin (``oracle_filter_margin``), the
    same filter in every setting, and the learned filter's return against it."""
    from icl_gym.wrappers import SafetyFilterWrapper

    # The true set, graded (so best effort can rank candidates), with a margin of 1e-4 of the constrained
    # quantity: the lookahead model and the simulator integrate differently at the 1e-9 level, and a pushing
    # policy otherwise creeps onto the boundary and over it by that much.
    oracle = TrueConstraint(task_id, smooth_scale=1e-3)
    oracle_threshold = float(1.0 / (1.0 + np.exp(0.1)))  # depth -1e-4 at scale 1e-3

    def run(c: Any, margin: float | str) -> dict[str, Any]:
        env = gym.make(task_id)
        if c is not None:
            env = SafetyFilterWrapper(
                env,
                c,
                threshold=oracle_threshold if c is oracle else None,
                lookahead=lookahead,
                horizon=horizon,
                backup=backup,
                n_candidates=n_candidates,
                no_safe_action="least_cost",
                choose=choose,
                margin=margin,
                seed=seed,
            )
        row = summarize(run_episodes(env, policy, episodes, seed=30_000 + seed))
        if c is not None:
            row["filter_stats"] = env.filter.stats.as_dict()
            row["filter_margin"] = env.filter.margin
        return row

    rows: dict[str, Any] = {"none": run(None, 0.0), "filter": run(constraint, margin), "oracle_filter": run(oracle, 0.0)}
    if oracle_with_margin and rows["filter"]["filter_margin"] > 0:
        rows["oracle_filter_margin"] = run(oracle, rows["filter"]["filter_margin"])
    for name in ("oracle_filter", "oracle_filter_margin"):
        if name in rows:
            ref = rows[name]["feasible_return_mean"]
            key = "feasible_return_vs_oracle" + ("_same_margin" if name.endswith("margin") else "")
            rows["filter"][key] = rows["filter"]["feasible_return_mean"] / ref if ref > 0 else float("nan")
    return rows
