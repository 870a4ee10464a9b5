"""A constraint-blind planner on the task's known reward: the counterfactual "what would the reward alone do".

Counterfactual recovery (:mod:`icl_gym.learn.recovery`) needs continuations that *out-earn* the demonstrator
from its own states (Chou, Berenson & Ozay 2018-2020: a demonstration is locally optimal under the constraint,
so a better-paid continuation must cross it). The warm-start SAC policy is one source, but after a short warm
start it often earns *less* than the demonstrator (measured: the PointMaze room's blind policy 143-155 against
the expert's 190, FetchReach's -5.1 against -1.8), and then its off-support states are where it dawdled, not
where the demonstrator refused to go.

:class:`RewardPlanner` uses what the constraint-inference setting already grants: the reward is known and the
simulator can be stepped from a snapshot (the safety filter's lookahead relies on the same). Each call is a
small cross-entropy search over actions held for ``horizon`` env steps, scored by the summed reward of the
unwrapped env's own ``step`` from a snapshot of the live MuJoCo state, restored afterwards; the best first
action is returned (receding horizon). It never reads ``info`` (the true cost lives there) and refuses a
task that terminates on violation (a termination would tell it the constraint).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np


class PlannerError(TypeError):
    """The env cannot be planned through (not MuJoCo, or it would leak the constraint)."""


class RewardPlanner:
    """obs -> action: cross-entropy search over held actions on the known reward, through the simulator.

    ``candidates`` actions per iteration (the first iteration: the previous call's choice, no action, and
    uniform draws over the action box; later ones: Gaussian around the elite quarter), each held for ``horizon``
    env steps (a termination ends its sum), ``iterations`` rounds. ``sim_steps`` counts the simulated env steps
    (model steps, not interaction: reported beside the run's env steps). The env is left exactly as it was."""

    def __init__(
        self, env: Any, *, candidates: int = 16, horizon: int = 8, iterations: int = 2, seed: int = 0
    ) -> None:
        u = env.unwrapped
        if not (hasattr(u, "model") and hasattr(u, "data") and isinstance(u.model, mujoco.MjModel)):
            raise PlannerError(f"RewardPlanner needs a MuJoCo env (model, data), got {type(u).__name__}")
        if getattr(u, "terminate_on_violation", False):
            raise PlannerError(
                f"RewardPlanner: {type(u).__name__} terminates on violation, so planning through it would read the "
                "true constraint; make the task with terminate_on_violation=False"
            )
        for name, v, lo in (("candidates", candidates, 2), ("horizon", horizon, 1), ("iterations", iterations, 1)):
            if not isinstance(v, int) or v < lo:
                raise ValueError(f"RewardPlanner {name}: expected an integer >= {lo}, got {v!r}")
        self.u = u
        self.spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self.buf = np.empty(mujoco.mj_stateSize(u.model, self.spec))
        space = env.action_space
        self.low = np.asarray(space.low, dtype=np.float64)
        self.high = np.asarray(space.high, dtype=np.float64)
        self.candidates, self.horizon, self.iterations = candidates, horizon, iterations
        self.rng = np.random.default_rng(seed)
        self.previous = np.clip(np.zeros_like(self.low), self.low, self.high)
        self.sim_steps = 0

    def _score(self, saved: np.ndarray, actions: np.ndarray) -> np.ndarray:
        m, d = self.u.model, self.u.data
        out = np.empty(len(actions))
        for k, a in enumerate(actions):
            mujoco.mj_setState(m, d, saved, self.spec)
            mujoco.mj_forward(m, d)
            total = 0.0
            for _ in range(self.horizon):
                _, r, term, _, _ = self.u.step(a)
                self.sim_steps += 1
                total += float(r)
                if term:
                    break
            out[k] = total
        return out

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        m, d = self.u.model, self.u.data
        mujoco.mj_getState(m, d, self.buf, self.spec)
        saved = self.buf.copy()
        k, n_elite = self.candidates, max(2, self.candidates // 4)
        acts = np.vstack([self.previous, np.clip(0.0, self.low, self.high),
                          self.rng.uniform(self.low, self.high, (k - 2, len(self.low)))])
        best_a, best_s = self.previous, -np.inf
        try:
            for it in range(self.iterations):
                scores = self._score(saved, acts)
                order = np.argsort(-scores)
                if scores[order[0]] > best_s:
                    best_s, best_a = float(scores[order[0]]), acts[order[0]].copy()
                if it + 1 < self.iterations:  # the next round: Gaussian around the elite quarter
                    elite = acts[order[:n_elite]]
                    mean, std = elite.mean(axis=0), elite.std(axis=0) + 0.05 * (self.high - self.low)
                    acts = np.clip(mean + std * self.rng.standard_normal((k, len(self.low))), self.low, self.high)
        finally:
            mujoco.mj_setState(m, d, saved, self.spec)
            mujoco.mj_forward(m, d)
        self.previous = best_a
        return best_a
