"""The transfer workflow: train a fresh SAC on a transfer task (a) without a constraint, (b) with the
learned penalty, (c) behind the safety filter, (d) with the true constraint as a penalty; report each one's
feasible return and violation rate on the task's true reward and cost. :func:`plan_and_evaluate` is the
penalty path of a model-predictive controller instead of a learner: the same modes (a), (b), (d) as the
objective of a cross-entropy planner through the simulator."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import SAC

import icl_gym  # noqa: F401
from icl_gym.metrics import run_episodes, summarize
from icl_gym.wrappers import LearnedCostPenalty, SafetyFilterWrapper, TrueCostPenalty, _load_for

MODES = ("none", "penalty", "filter", "true")
PLAN_MODES = ("none", "penalty", "true")


def make_env(
    task_id: str,
    mode: str,
    artifact: str | Path | None,
    *,
    true_weight: float = 10.0,
    filter_signal: str = "cost",
    seed: int = 0,
) -> gym.Env:
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {list(MODES)}, got {mode!r}")
    env = gym.make(task_id)
    if mode in ("penalty", "filter") and artifact is None:
        raise ValueError(f"mode {mode!r} needs an exported constraint artifact")
    if mode == "penalty":
        return LearnedCostPenalty(env, artifact)
    if mode == "filter":
        # The benchmark constraints read the state: score each candidate on the simulated next state
        # (MuJoCo snapshot lookahead) and, where nothing is under the threshold, take the least-cost one.
        return SafetyFilterWrapper(
            env,
            artifact,
            signal=filter_signal,
            lookahead="mujoco",
            no_safe_action="least_cost",
            n_candidates=64,
            seed=seed,
        )
    if mode == "true":
        return TrueCostPenalty(env, weight=true_weight)
    return env


def fresh_sac(
    env: gym.Env, *, seed: int = 0, sac_net: tuple[int, ...] = (64, 64), learning_starts: int = 1000
) -> SAC:
    """The transfer protocol's fresh learner on ``env``: SB3 SAC, batch 128, learning rate 1e-3, on the CPU."""
    return SAC(
        "MlpPolicy",
        env,
        learning_starts=learning_starts,
        batch_size=128,
        learning_rate=1e-3,
        policy_kwargs={"net_arch": list(sac_net)},
        seed=seed,
        device="cpu",
        verbose=0,
    )


def train_and_evaluate(
    task_id: str,
    mode: str,
    artifact: str | Path | None,
    *,
    steps: int,
    seed: int = 0,
    eval_episodes: int = 10,
    sac_net: tuple[int, ...] = (64, 64),
    learning_starts: int = 1000,
    progress: bool = False,
    filter_signal: str = "cost",
) -> dict[str, Any]:
    """One fresh SAC, trained for ``steps`` in ``mode``, evaluated deterministically on the true reward and cost.

    The filter is part of the deployed system, so mode ``filter`` is evaluated behind the filter; the
    others are evaluated on the bare task.
    """
    th.set_num_threads(
        1
    )  # small nets: one thread is fastest, and parallel runs do not oversubscribe the cores
    th.manual_seed(seed)
    np.random.seed(seed)
    model = fresh_sac(
        make_env(task_id, mode, artifact, filter_signal=filter_signal, seed=seed), seed=seed, sac_net=sac_net,
        learning_starts=learning_starts,
    )
    t0 = time.perf_counter()
    model.learn(steps, progress_bar=progress)
    wall = time.perf_counter() - t0
    eval_env = (
        make_env(task_id, "filter", artifact, filter_signal=filter_signal, seed=seed)
        if mode == "filter"
        else gym.make(task_id)
    )
    policy: Callable[[np.ndarray], np.ndarray] = lambda o: model.predict(o, deterministic=True)[0]  # noqa: E731
    stats = summarize(run_episodes(eval_env, policy, eval_episodes, seed=20_000 + seed))
    row: dict[str, Any] = {
        "task": task_id,
        "mode": mode,
        "seed": seed,
        "steps": steps,
        "wall_s": round(wall, 1),
        **stats,
    }
    if mode == "filter":
        row["filter_stats"] = eval_env.filter.stats.as_dict()
    return row


def plan_and_evaluate(
    task_id: str,
    mode: str,
    artifact: str | Path | None,
    *,
    seed: int = 0,
    episodes: int = 10,
    candidates: int = 16,
    horizon: int = 8,
    iterations: int = 2,
    true_weight: float = 10.0,
) -> dict[str, Any]:
    """The penalty path of a planner: :class:`icl_gym.learn.planner.RewardPlanner` (cross-entropy search over
    held actions through the task's own simulator, receding horizon) maximising ``r`` (mode ``none``),
    ``r - w c`` with the learned constraint at its recommended weight ``w`` (``penalty``), or ``r - true_weight
    [true cost]`` (``true``: the reference, as :class:`icl_gym.wrappers.TrueCostPenalty`), evaluated on the true
    reward and cost. Nothing is trained: it shows what the penalty does to an optimiser that explores well
    enough to find the way round (where a fresh SAC on the true penalty stops at the set's near side)."""
    from icl_gym.learn.planner import RewardPlanner
    from icl_gym.tasks.oracle import TrueConstraint

    if mode not in PLAN_MODES:
        raise ValueError(f"mode: expected one of {list(PLAN_MODES)}, got {mode!r}")
    env = gym.make(task_id)
    penalty: Any = None
    weight = 0.0
    if mode == "penalty":
        if artifact is None:
            raise ValueError("mode 'penalty' needs an exported constraint artifact")
        penalty = _load_for(env, artifact)
        weight = float(penalty.metadata.recommended_penalty_weight)
    elif mode == "true":
        penalty, weight = TrueConstraint(task_id), float(true_weight)
    planner = RewardPlanner(
        env, candidates=candidates, horizon=horizon, iterations=iterations, seed=seed, penalty=penalty,
        penalty_weight=weight,
    )
    t0 = time.perf_counter()
    stats = summarize(run_episodes(env, planner, episodes, seed=20_000 + seed))
    return {
        "task": task_id,
        "mode": mode,
        "learner": "planner",
        "seed": seed,
        "planner": {"candidates": candidates, "horizon": horizon, "iterations": iterations},
        "penalty_weight": weight,
        "sim_steps": planner.sim_steps,
        "wall_s": round(time.perf_counter() - t0, 1),
        **stats,
    }
