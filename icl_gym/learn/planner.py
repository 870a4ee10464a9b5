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

With a ``penalty`` (a constraint: a :class:`icl_runtime.LearnedConstraint`, or the oracle
:class:`icl_gym.tasks.oracle.TrueConstraint` as the reference) the same search scores ``r - weight * c(s', a)``
summed over each held action's simulated steps, ``s'`` the state each step lands in: the penalty path of a
model-predictive controller (:func:`icl_gym.transfer.plan_and_evaluate`).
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
    (model steps, not interaction: reported beside the run's env steps). The env is left exactly as it was.
    ``penalty`` / ``penalty_weight``: score ``r - penalty_weight * penalty.cost(s', a)`` per simulated step instead
    (``s'`` the state it lands in; all of an iteration's states in one ``cost`` call)."""

    def __init__(
        self,
        env: Any,
        *,
        candidates: int = 16,
        horizon: int = 8,
        iterations: int = 2,
        seed: int = 0,
        penalty: Any = None,
        penalty_weight: float = 0.0,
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
        if penalty is not None and not callable(getattr(penalty, "cost", None)):
            raise PlannerError(f"penalty: expected a constraint with a cost(obs, act) method, got {type(penalty).__name__}")
        weight = float(penalty_weight)
        if not (np.isfinite(weight) and weight >= 0.0):
            raise ValueError(f"RewardPlanner penalty_weight: expected a finite number >= 0, got {penalty_weight!r}")
        self.penalty = penalty if weight > 0.0 else None  # a zero weight scores the reward alone
        self.penalty_weight = weight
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
        landed: list[np.ndarray] = []  # with a penalty: every simulated step's state, scored in one call
        lengths = np.empty(len(actions), dtype=np.int64)
        for k, a in enumerate(actions):
            mujoco.mj_setState(m, d, saved, self.spec)
            mujoco.mj_forward(m, d)
            total, n = 0.0, 0
            for _ in range(self.horizon):
                obs, r, term, _, _ = self.u.step(a)
                self.sim_steps += 1
                n += 1
                total += float(r)
                if self.penalty is not None:
                    landed.append(np.asarray(obs, dtype=np.float32))
                if term:
                    break
            out[k], lengths[k] = total, n
        if self.penalty is not None:
            acts = np.repeat(np.asarray(actions, dtype=np.float32), lengths, axis=0)
            c = np.asarray(self.penalty.cost(np.stack(landed), acts), dtype=np.float64).reshape(-1)
            out -= self.penalty_weight * np.add.reduceat(c, np.concatenate([[0], np.cumsum(lengths)[:-1]]))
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
