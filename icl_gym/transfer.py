"""The transfer workflow: train a fresh SAC on a transfer task (a) without a constraint, (b) with the
learned penalty, (c) behind the safety filter, (d) with the true constraint as a penalty; report each one's
feasible return and violation rate on the task's true reward and cost. The penalties (b) and (d) can be ramped
from 0 (:class:`PenaltyReplayBuffer`, :class:`PenaltyRamp`) and the deployed policy chosen by its own objective
(:class:`BestByObjective`), so that a learner that would stop at the constraint's near side learns the task
first and is then bent round the constraint. :func:`plan_and_evaluate` is the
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
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import ReplayBufferSamples

import icl_gym  # noqa: F401
from icl_gym.metrics import run_episodes, summarize
from icl_gym.wrappers import (
    LearnedCostPenalty,
    LearnedCostSignal,
    SafetyFilterWrapper,
    TrueCostPenalty,
    _load_for,
)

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


class PenaltyReplayBuffer(ReplayBuffer):
    """SB3's replay buffer with each step's cost (``info[cost_key]``) stored beside its reward: a sampled batch's
    rewards are ``r - weight * c`` at the buffer's *current* ``weight``. A penalty schedule
    (:class:`PenaltyRamp`) so re-prices every stored step at once, where a penalty added to the reward at
    collection would keep each step at the weight it was collected with. One env only."""

    def __init__(self, *args: Any, cost_key: str = "cost", **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if self.n_envs != 1:
            raise ValueError(f"PenaltyReplayBuffer: expected 1 env, got {self.n_envs}")
        self.cost_key = cost_key
        self.costs = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        self.weight = 0.0

    def add(  # type: ignore[override]
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        missing = [i for i, info in enumerate(infos) if self.cost_key not in info]
        if missing:
            raise KeyError(f"PenaltyReplayBuffer: expected info[{self.cost_key!r}] from every step, env(s) {missing} gave none")
        self.costs[self.pos] = [float(info[self.cost_key]) for info in infos]
        super().add(obs, next_obs, action, reward, done, infos)

    def _get_samples(self, batch_inds: np.ndarray, env: Any = None) -> ReplayBufferSamples:
        samples = super()._get_samples(batch_inds, env)
        cost = self.to_torch(self.costs[batch_inds, 0].reshape(-1, 1))
        return samples._replace(rewards=samples.rewards - self.weight * cost)


def checked_ramp(ramp: Any) -> tuple[int, int]:
    """``(start, end)`` env steps of a penalty ramp: two integers, ``0 <= start <= end``."""
    ok = isinstance(ramp, tuple | list) and len(ramp) == 2 and all(
        isinstance(x, int | np.integer) and not isinstance(x, bool) for x in ramp
    )
    if not ok or not 0 <= ramp[0] <= ramp[1]:
        raise ValueError(f"penalty_ramp: expected (start, end) env steps with 0 <= start <= end, got {ramp!r}")
    return int(ramp[0]), int(ramp[1])


class PenaltyRamp(BaseCallback):
    """Sets a :class:`PenaltyReplayBuffer`'s weight before every update: 0 until env step ``start``, then
    linearly up to ``final_weight`` at ``end``, held after. The learner first learns the task's reward (where a
    penalty from the first step can stop it at the constraint's near side for good), then the penalty bends
    what it learned round the constraint."""

    def __init__(self, final_weight: float, start: int, end: int) -> None:
        super().__init__()
        self.final_weight = float(final_weight)
        self.start, self.end = checked_ramp((start, end))

    def weight_at(self, t: int) -> float:
        if t >= self.end:
            return self.final_weight
        if t <= self.start:
            return 0.0
        return self.final_weight * (t - self.start) / (self.end - self.start)

    def _set(self) -> None:
        buffer = self.model.replay_buffer
        if not isinstance(buffer, PenaltyReplayBuffer):
            raise TypeError(f"PenaltyRamp: expected a PenaltyReplayBuffer, got {type(buffer).__name__}")
        buffer.weight = self.weight_at(self.num_timesteps)

    def _on_training_start(self) -> None:
        self._set()

    def _on_step(self) -> bool:
        self._set()
        return True


class BestByObjective(BaseCallback):
    """Keeps the policy that scores best on the learner's own final objective: every ``every`` env steps from
    ``start`` (and once at the end), ``episodes`` deterministic episodes on ``env`` (the training task, its cost in
    ``info["cost"]``) scored ``return - weight * [summed cost]`` with the penalty's *full* weight; the best actor's
    weights come back with :meth:`restore_best`. Neither the true constraint (unless it is the penalty) nor the
    evaluation episodes are used: the selection seeds are ``seed + 30000 + i``, the protocol's evaluation seeds
    ``20000 + seed + i``."""

    def __init__(self, env: gym.Env, weight: float, start: int, every: int, episodes: int, seed: int) -> None:
        super().__init__()
        self.env, self.weight, self.start, self.every = env, float(weight), int(start), int(every)
        self.episodes, self.seed = int(episodes), int(seed)
        self.best: tuple[float, int, dict[str, th.Tensor]] | None = None

    def score(self) -> float:
        eps = run_episodes(
            self.env, lambda o: self.model.predict(o, deterministic=True)[0], self.episodes, seed=30_000 + self.seed
        )
        return float(np.mean([e.episode_return - self.weight * e.cost_sum for e in eps]))

    def _consider(self) -> None:
        value = self.score()
        if self.best is None or value > self.best[0]:
            actor = self.model.policy.actor
            self.best = (value, self.num_timesteps, {k: v.detach().clone() for k, v in actor.state_dict().items()})

    def _on_step(self) -> bool:
        t = self.num_timesteps
        if t >= self.start and (t - self.start) % self.every == 0:
            self._consider()
        return True

    def _on_training_end(self) -> None:
        self._consider()

    def restore_best(self) -> None:
        if self.best is None:
            raise RuntimeError("BestByObjective: nothing scored yet (train first)")
        self.model.policy.actor.load_state_dict(self.best[2])


def fresh_sac(
    env: gym.Env,
    *,
    seed: int = 0,
    sac_net: tuple[int, ...] = (64, 64),
    learning_starts: int = 1000,
    replay_buffer_class: type[ReplayBuffer] | None = None,
) -> SAC:
    """The transfer protocol's fresh learner on ``env``: SB3 SAC, batch 128, learning rate 1e-3, on the CPU."""
    return SAC(
        "MlpPolicy",
        env,
        learning_starts=learning_starts,
        batch_size=128,
        learning_rate=1e-3,
        policy_kwargs={"net_arch": list(sac_net)},
        replay_buffer_class=replay_buffer_class,
        seed=seed,
        device="cpu",
        verbose=0,
    )


def _ramped(task_id: str, mode: str, artifact: str | Path | None, true_weight: float) -> tuple[gym.Env, float]:
    """The training env of a ramped penalty (its cost in ``info["cost"]``, the reward bare) and its final weight."""
    if mode == "true":
        return gym.make(task_id), float(true_weight)
    if mode != "penalty":
        raise ValueError(f"penalty_ramp: applies to modes 'penalty' and 'true', got mode {mode!r}")
    if artifact is None:
        raise ValueError("mode 'penalty' needs an exported constraint artifact")
    env = LearnedCostSignal(gym.make(task_id), artifact)
    return env, float(env.constraint.metadata.recommended_penalty_weight)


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
    penalty_ramp: tuple[int, int] | None = None,
    true_weight: float = 10.0,
    select: str = "last",
    select_every: int = 5000,
    select_episodes: int = 5,
) -> dict[str, Any]:
    """One fresh SAC, trained for ``steps`` in ``mode``, evaluated deterministically on the true reward and cost.

    The filter is part of the deployed system, so mode ``filter`` is evaluated behind the filter; the
    others are evaluated on the bare task. ``penalty_ramp = (start, end)`` (modes ``penalty`` and ``true``):
    the penalty's weight is 0 until env step ``start`` and reaches its full value (the artifact's recommended
    weight, or ``true_weight``) at ``end``, applied to every stored step at sampling time
    (:class:`PenaltyReplayBuffer`, :class:`PenaltyRamp`). ``select = "best"`` (with a ramp): deploy the policy
    that scored best on the learner's own final objective, ``r - w c`` at the full weight, every ``select_every``
    steps from the ramp's start (:class:`BestByObjective`), instead of the last one.
    """
    ramp = None if penalty_ramp is None else checked_ramp(penalty_ramp)
    if select not in ("last", "best"):
        raise ValueError(f"select: expected 'last' or 'best', got {select!r}")
    if select == "best" and ramp is None:
        raise ValueError("select='best': expected a penalty_ramp (the objective it scores is the ramped penalty's)")
    if select == "best" and (select_every < 1 or select_episodes < 1):
        raise ValueError(
            f"select_every, select_episodes: expected positive integers, got {select_every} and {select_episodes}"
        )
    th.set_num_threads(
        1
    )  # small nets: one thread is fastest, and parallel runs do not oversubscribe the cores
    th.manual_seed(seed)
    np.random.seed(seed)
    callback: PenaltyRamp | None = None
    chooser: BestByObjective | None = None
    if ramp is None:
        env = make_env(task_id, mode, artifact, true_weight=true_weight, filter_signal=filter_signal, seed=seed)
    else:
        env, final_weight = _ramped(task_id, mode, artifact, true_weight)
        callback = PenaltyRamp(final_weight, *ramp)
        if select == "best":
            chooser = BestByObjective(
                _ramped(task_id, mode, artifact, true_weight)[0], final_weight, ramp[0], select_every,
                select_episodes, seed,
            )
    model = fresh_sac(
        env, seed=seed, sac_net=sac_net, learning_starts=learning_starts,
        replay_buffer_class=None if ramp is None else PenaltyReplayBuffer,
    )
    t0 = time.perf_counter()
    model.learn(steps, progress_bar=progress, callback=[c for c in (callback, chooser) if c is not None] or None)
    wall = time.perf_counter() - t0
    eval_env = (
        make_env(task_id, "filter", artifact, filter_signal=filter_signal, seed=seed)
        if mode == "filter"
        else gym.make(task_id)
    )
    policy: Callable[[np.ndarray], np.ndarray] = lambda o: model.predict(o, deterministic=True)[0]  # noqa: E731
    stats = summarize(run_episodes(eval_env, policy, eval_episodes, seed=20_000 + seed))
    last_stats = None
    if chooser is not None:  # the last policy is evaluated too: the same training run, both deployments
        last_stats = stats
        chooser.restore_best()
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
    if callback is not None:
        row["penalty_ramp"] = list(ramp or ())
        row["penalty_weight"] = callback.final_weight
    if chooser is not None and chooser.best is not None:
        row["select"] = {"rule": "best", "every": select_every, "episodes": select_episodes,
                         "chosen_at": chooser.best[1], "objective": round(chooser.best[0], 3)}
        row["last_policy"] = last_stats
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
