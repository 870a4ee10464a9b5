"""Scripted experts for the FMU tasks: a constraint-blind greedy controller behind an exact-model filter.

The expert's model is the FMU itself (its own instance, reset to the observed state, which for icl-gym's plants
is the full state): each step it takes the action closest to the greedy one whose trajectory (that action once,
then the safe backup action for ``horizon - 1`` steps) keeps the constrained variable ``margin`` inside the
limit. This is the planner the tasks' true constraint allows, so its demonstrations are near-optimal and
violation-free; the learner never sees it, only its rollouts.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from icl_gym.fmu.env import FmuConstrained
from icl_runtime.fmu import FmuPlant


def greedy_controller(env: FmuConstrained) -> Callable[[np.ndarray], np.ndarray]:
    """The task's constraint-blind controller: full input for ``maximize``; for ``track``, a saturated PD law on
    the tracked variable and the next observed one (its rate, as for the cart's ``[x, v]``)."""
    high, low = env.action_space.high.astype(np.float64), env.action_space.low.astype(np.float64)
    if env.reward_mode == "maximize":
        return lambda obs: high.copy()
    i = env.obs_names.index(env.reward_variable)
    if i + 1 >= len(env.obs_names):
        raise ValueError(f"greedy_controller: 'track' needs the rate of {env.reward_variable!r} observed after it")
    sp = env.setpoint

    def pd(obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float64)
        return np.clip(np.full_like(high, 4.0 * (sp - o[i]) - 4.0 * o[i + 1]), low, high)

    return pd


class FmuSafeGreedyExpert:
    """``greedy`` filtered through the task's FMU with the true constraint tightened by ``margin``."""

    def __init__(
        self, task_id: str, *, margin: float, horizon: int, n_candidates: int = 41
    ) -> None:
        env = gym.make(task_id)
        u = env.unwrapped
        if not isinstance(u, FmuConstrained):
            raise TypeError(f"FmuSafeGreedyExpert needs an ICL/Fmu* task, got {type(u).__name__}")
        self.greedy = greedy_controller(u)
        self.spec, self.margin, self.horizon = u.constraint, float(margin), int(horizon)
        self.obs_names = list(u.obs_names)
        self.plant = FmuPlant(
            u.fmu_path,
            inputs=u.input_names,
            outputs=u.obs_names,
            step_size=u.step_size,
            parameters=u.plant.parameters,
        )
        self.low = u.action_space.low.astype(np.float64)
        self.high = u.action_space.high.astype(np.float64)
        self.grid = np.linspace(self.low, self.high, n_candidates)
        self.backup = np.clip(np.zeros_like(self.low), self.low, self.high)
        self.k = u.constraint_obs_index
        self.params = {"margin": margin, "horizon": horizon, "n_candidates": n_candidates}
        env.close()

    def _safe(self, obs: np.ndarray, a: np.ndarray) -> bool:
        self.plant.reset(dict(zip(self.obs_names, map(float, obs), strict=True)))
        limit = self.spec.threshold - self.margin if self.spec.direction == "above" else self.spec.threshold + self.margin
        act = a
        for _ in range(self.horizon):
            y = self.plant.step(act)[self.k]
            if (y > limit) if self.spec.direction == "above" else (y < limit):
                return False
            act = self.backup
        return True

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float64)
        g = self.greedy(o)
        if self._safe(o, g):
            return g
        order = np.argsort(np.linalg.norm(self.grid - g, axis=1), kind="stable")
        for j in order:
            if self._safe(o, self.grid[j]):
                return self.grid[j].copy()
        return self.backup.copy()


EXPERTS: dict[str, dict[str, Any]] = {
    "ICL/FmuOvenConstrained-v0": {"margin": 2.0, "horizon": 15},
    "ICL/FmuOvenHotRoomConstrained-v0": {"margin": 2.0, "horizon": 15},
    "ICL/FmuCartConstrained-v0": {"margin": 0.02, "horizon": 3},
    "ICL/FmuCartFarHeavyConstrained-v0": {"margin": 0.02, "horizon": 3},
}
