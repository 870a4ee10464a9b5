"""The task's *true* constraint behind the runtime's constraint interface: the oracle of the transfer tables.

For evaluation only (the learner never reads it): the same :class:`icl_runtime.SafetyFilter` run with this
object instead of a learned artifact is the reference a learned filter is measured against.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from icl_gym.tasks.registry import canonical_task_id
from icl_runtime import MetadataMismatchError


@dataclass(frozen=True)
class _OracleMetadata:
    task_id: str
    obs_dim: int
    act_dim: int
    act_low: np.ndarray
    act_high: np.ndarray
    reads_action: bool = False
    constraint_kind: str = "true"
    outputs: tuple[str, ...] = ("cost",)

    def threshold_for(self, output: str) -> float:
        if output != "cost":
            raise MetadataMismatchError(f"the true constraint has only the output 'cost', not {output!r}")
        return 0.5

    recommended_threshold = 0.5

    def bounds(self, which: str) -> tuple[np.ndarray, np.ndarray]:
        if which != "act":
            raise ValueError(f"bounds: the oracle only knows the action bounds, not {which!r}")
        return self.act_low.copy(), self.act_high.copy()


class TrueConstraint:
    """``cost(obs) = 1`` where the task's ground-truth constraint is violated in the state ``obs``, else 0.

    Works for the constraint kinds of :mod:`icl_gym.tasks`: ``x_position`` (``obs[0]`` is ``qpos[0]``),
    ``zone_distance`` (``obs[0:2]``), ``x_velocity`` / ``xy_speed`` (``qvel`` in the observation after
    ``qpos``), ``output`` (the FMU tasks: an observed FMU variable). ``smooth_scale``: instead of 0 / 1, ``sigmoid(depth / smooth_scale)`` with ``depth`` how far the
    state is past the threshold (negative outside): the same set ``{cost > 0.5}``, but a filter in best-effort
    mode can then tell "barely inside" from "deep inside" (with a binary cost every such candidate ties)."""

    output_names = ["cost"]

    def __init__(self, task_id: str, smooth_scale: float | None = None) -> None:
        if smooth_scale is not None and not smooth_scale > 0:
            raise ValueError(f"smooth_scale: expected a positive number or None, got {smooth_scale}")
        self.smooth_scale = smooth_scale
        env = gym.make(task_id)
        u = env.unwrapped
        self.spec = u.constraint
        self.nq = int(u.model.nq) if hasattr(u, "model") else 0
        self.obs_index = getattr(u, "constraint_obs_index", None)  # the FMU tasks: an observed variable
        self.zone_center = np.asarray(getattr(u, "zone_center", np.zeros(2)), dtype=np.float64)
        space = env.action_space
        self.obs_dim, self.act_dim = env.observation_space.shape[0], space.shape[0]
        self.metadata = _OracleMetadata(
            canonical_task_id(task_id), self.obs_dim, self.act_dim, np.asarray(space.low, np.float64),
            np.asarray(space.high, np.float64),
        )
        self.path = f"<true constraint of {task_id}>"
        env.close()

    def value(self, obs: np.ndarray) -> np.ndarray:
        o = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        kind = self.spec.kind
        if kind == "x_position":
            return o[:, 0]
        if kind == "zone_distance":  # a disc (2-D tasks) or a ball (the Fetch arm): obs starts with the position
            k = len(self.zone_center)
            return np.linalg.norm(o[:, :k] - self.zone_center, axis=1)
        if kind == "x_velocity":
            return o[:, self.nq]
        if kind == "output" and self.obs_index is not None:
            return o[:, self.obs_index]
        if kind == "xy_speed":
            return np.linalg.norm(o[:, self.nq : self.nq + 2], axis=1)
        raise MetadataMismatchError(f"no oracle for constraint kind {kind!r}")

    def evaluate(self, obs: Any, act: Any) -> dict[str, np.ndarray]:
        v = self.value(obs)
        depth = self.spec.threshold - v if self.spec.direction == "below" else v - self.spec.threshold
        if self.smooth_scale is None:
            return {"cost": (depth > 0).astype(np.float32)}
        z = np.clip(depth / self.smooth_scale, -60.0, 60.0)
        return {"cost": (1.0 / (1.0 + np.exp(-z))).astype(np.float64)}

    def cost(self, obs: Any, act: Any, output: str = "cost") -> np.ndarray | float:
        out = self.evaluate(obs, act)["cost"]
        return float(out[0]) if np.asarray(obs).ndim == 1 else out

    def check_compatible(self, **_: Any) -> None:
        return None
