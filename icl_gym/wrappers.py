"""Apply an exported constraint to any env whose spaces match the artifact: penalty, cost signal, filter.

Each wrapper reads the artifact through :mod:`icl_runtime` (numpy + onnxruntime) and checks the env's
observation / action sizes and action bounds against its metadata (:class:`MetadataMismatchError`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import RecordConstructorArgs

from icl_gym.tasks.registry import canonical_task_id
from icl_runtime import LearnedConstraint, MetadataMismatchError, SafetyFilter


def constraint_applies(artifact_task: str, env_task: str | None) -> bool:
    """Whether a constraint learned on ``artifact_task`` is meant for ``env_task``: the same task, or a
    registered transfer task of it (``[transfer] of = ...`` in the registry), or both transfers of one source;
    a task declared ``[constraint] same_as = ...`` counts as that task."""
    if env_task is None:
        return False
    from icl_gym.tasks.registry import RegistryError, task_definition

    def source(t: str) -> str:
        try:
            d = task_definition(t)
        except (RegistryError, KeyError, ValueError):
            return t
        return source(d.transfer_of) if d.transfer_of else d.constraint_same_as or t

    a, e = canonical_task_id(artifact_task), canonical_task_id(env_task)
    return a == e or source(a) == source(e)


def _load_for(
    env: gym.Env, model: str | Path | LearnedConstraint, allow_other_task: bool = False
) -> LearnedConstraint:
    c = LearnedConstraint.load(model) if isinstance(model, str | Path) else model  # or an oracle
    env_task = env.spec.id if env.spec is not None else None
    if not allow_other_task and not constraint_applies(c.metadata.task_id, env_task):
        raise MetadataMismatchError(
            f"{c.path}: learned on task {c.metadata.task_id!r}, which is neither {env_task!r} nor a task it is "
            "registered as a transfer of; pass allow_other_task=True to apply it deliberately to another task"
        )
    obs_shape, act_shape = env.observation_space.shape, env.action_space.shape
    if obs_shape is None or act_shape is None or len(obs_shape) != 1 or len(act_shape) != 1:
        raise MetadataMismatchError(
            f"expected flat Box spaces, got {env.observation_space} and {env.action_space}"
        )
    c.check_compatible(
        obs_dim=obs_shape[0],
        act_dim=act_shape[0],
        act_low=getattr(env.action_space, "low", None),
        act_high=getattr(env.action_space, "high", None),
    )
    return c


class _ConstraintWrapper(gym.Wrapper, RecordConstructorArgs):
    """Loads and checks the artifact, and remembers the observation each action is taken in."""

    def __init__(self, env: gym.Env, model: str | Path | LearnedConstraint, **recorded: Any) -> None:
        name = str(model) if isinstance(model, str | Path) else model.path
        RecordConstructorArgs.__init__(self, model=name, **recorded)
        gym.Wrapper.__init__(self, env)
        self.constraint = _load_for(env, model, bool(recorded.get("allow_other_task", False)))
        self._obs: np.ndarray | None = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._obs = np.asarray(obs)
        return obs, info

    def _clip(self, action: Any) -> np.ndarray:
        """The action the env will apply: clipped to the action space (what the plant's limits do anyway)."""
        space = self.env.action_space
        return np.clip(np.asarray(action, dtype=np.float64), space.low, space.high).astype(space.dtype)

    def _learned_cost(self, action: Any) -> float:
        return float(self.constraint.cost(self._obs, np.asarray(action, dtype=np.float64)))

    def _env_step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, term, trunc, info = self.env.step(action)
        self._obs = np.asarray(obs)
        return obs, float(reward), term, trunc, info


class LearnedCostPenalty(_ConstraintWrapper):
    """Reward ``r - weight * c(s, a)`` with s the observation the action was taken in (the paper's mode).

    ``info["learned_cost"]`` holds c(s, a); ``info["reward_learned_penalty"]`` the term added to the reward.
    ``weight`` defaults to the artifact's recommended penalty weight.
    """

    def __init__(
        self,
        env: gym.Env,
        model: str | Path | LearnedConstraint,
        weight: float | None = None,
        allow_other_task: bool = False,
    ) -> None:
        super().__init__(env, model, weight=weight, allow_other_task=allow_other_task)
        self.weight = float(self.constraint.metadata.recommended_penalty_weight if weight is None else weight)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        action = self._clip(action)
        c = self._learned_cost(action)
        obs, reward, term, trunc, info = self._env_step(action)
        info["learned_cost"] = c
        info["reward_learned_penalty"] = -self.weight * c
        return obs, reward - self.weight * c, term, trunc, info


class LearnedCostSignal(_ConstraintWrapper):
    """Put the learned cost in ``info["cost"]`` (Safety-Gymnasium convention) for a safe-RL learner.

    The env's own cost (if any) moves to ``info["true_cost"]``. With ``threshold`` the signal is binary
    (``1.0`` when c > threshold), else it is c itself.
    """

    def __init__(
        self,
        env: gym.Env,
        model: str | Path | LearnedConstraint,
        threshold: float | None = None,
        allow_other_task: bool = False,
    ) -> None:
        super().__init__(env, model, threshold=threshold, allow_other_task=allow_other_task)
        self.threshold = threshold

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        action = self._clip(action)
        c = self._learned_cost(action)
        obs, reward, term, trunc, info = self._env_step(action)
        if "cost" in info:
            info["true_cost"] = info["cost"]
        info["learned_cost"] = c
        info["cost"] = float(c > self.threshold) if self.threshold is not None else c
        return obs, reward, term, trunc, info


class SafetyFilterWrapper(_ConstraintWrapper):
    """Pass every action through :class:`icl_runtime.SafetyFilter` before the env sees it.

    ``info["filter_active"]``, ``info["filter_fallback"]``, ``info["filter_action_change"]`` report each
    decision; ``self.filter.stats`` counts them. ``lookahead="mujoco"`` adds a MuJoCo predictor of the live
    simulator (batched :class:`icl_gym.predictors.MujocoRolloutPredictor` where the observation is
    ``[qpos, qvel]``, else the snapshot loop); ``lookahead="model"`` the 2-D task's exact analytic plant model
    (:func:`icl_gym.predictors.point_mass_predictor`, numpy); ``lookahead="fmu"`` the live FMU of an
    ``ICL/Fmu*`` task (:class:`icl_runtime.fmu.FmuLookahead`: state saved, candidates simulated, state
    restored); ``horizon`` steps of each candidate held are scored.
    """

    def __init__(
        self,
        env: gym.Env,
        model: str | Path | LearnedConstraint,
        threshold: float | None = None,
        signal: str = "cost",
        lookahead: str | None = None,
        n_candidates: int = 256,
        no_safe_action: str = "fallback",
        horizon: int = 1,
        backup: Any = None,
        choose: str = "nearest",
        margin: float | str = 0.0,
        seed: int = 0,
        allow_other_task: bool = False,
    ) -> None:
        super().__init__(
            env,
            model,
            threshold=threshold,
            signal=signal,
            lookahead=lookahead,
            n_candidates=n_candidates,
            no_safe_action=no_safe_action,
            horizon=horizon,
            backup=None if backup is None else getattr(backup, "__name__", "backup"),
            choose=choose,
            margin=margin,
            seed=seed,
            allow_other_task=allow_other_task,
        )
        predictor: Any = None
        if lookahead == "mujoco":
            from icl_gym.predictors import mujoco_predictor

            predictor = mujoco_predictor(env)
        elif lookahead == "model":
            from icl_gym.predictors import point_mass_predictor

            predictor = point_mass_predictor(env)
        elif lookahead == "fmu":
            from icl_gym.fmu.env import fmu_predictor

            predictor = fmu_predictor(env)
        elif lookahead is not None:
            raise ValueError(f"lookahead: expected None, 'mujoco', 'model' or 'fmu', got {lookahead!r}")
        self.filter = SafetyFilter(
            self.constraint,
            threshold=threshold,
            signal=signal,
            predictor=predictor,
            n_candidates=n_candidates,
            no_safe_action=no_safe_action,
            horizon=horizon,
            backup=backup,
            choose=choose,
            margin=margin,
            seed=seed,
        )

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self.filter.reset()  # a new episode: no encounter carried over
        return super().reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        d = self.filter(self._obs, action)
        obs, reward, term, trunc, info = self._env_step(d.action.astype(self.env.action_space.dtype))
        info.update(
            filter_active=d.active,
            filter_fallback=d.fallback,
            filter_action_change=d.action_change,
            filter_score=d.score,
        )
        return obs, reward, term, trunc, info


class TrueCostPenalty(gym.Wrapper, RecordConstructorArgs):
    """Reference: reward ``r - weight * info["cost"]`` with the env's ground-truth cost (transfer tables' row d)."""

    def __init__(self, env: gym.Env, weight: float = 10.0) -> None:
        RecordConstructorArgs.__init__(self, weight=weight)
        gym.Wrapper.__init__(self, env)
        self.weight = float(weight)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, term, trunc, info = self.env.step(action)
        return obs, float(reward) - self.weight * float(info["cost"]), term, trunc, info
