"""Small numpy plant models for the filter's lookahead (the :class:`icl_runtime.filter.Predictor` interface).

A deployer supplies the model of their own plant; this one is exact for the project's 2-D task
(``ICL/PointNav*``: a point mass with a motor per axis and linear damping), so the numpy-only example and
README run without a simulator. For MuJoCo plants use ``icl_gym.predictors`` (it needs mujoco).
"""

from __future__ import annotations

from typing import Any

import numpy as np


class DampedPointMass:
    """``m dv/dt = gear a - damping v`` per axis, ``dx/dt = v``, integrated exactly over each step of ``dt``.

    Observations are ``[x, y, vx, vy]``, optionally followed by entries the plant does not change (the goal
of a goal-observing task: carried through the prediction as they are); actions ``[ax, ay]`` in [-1, 1]
(clipped as the motors are)."""

    def __init__(self, mass: float = 1.0, gear: float = 2.0, damping: float = 2.0, dt: float = 0.05) -> None:
        if min(mass, gear, damping, dt) <= 0:
            raise ValueError(
                f"DampedPointMass: expected positive mass, gear, damping, dt; got {mass}, {gear}, {damping}, {dt}"
            )
        self.k = damping / mass
        self.gain = gear / damping
        self.decay = float(np.exp(-self.k * dt))
        self.dt = dt

    def _step(self, pos: np.ndarray, vel: np.ndarray, act: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v_inf = self.gain * np.clip(act, -1.0, 1.0)  # the speed the motor force settles at
        new_vel = v_inf + (vel - v_inf) * self.decay
        new_pos = pos + v_inf * self.dt + (vel - v_inf) * (1.0 - self.decay) / self.k
        return new_pos, new_vel

    def rollout(self, obs: np.ndarray, actions: np.ndarray, horizon: int) -> np.ndarray:
        """Each candidate held for ``horizon`` steps: observations ``(K, horizon, obs_dim)``."""
        return self.rollout_backup(obs, actions, horizon, backup=None)

    def rollout_backup(
        self, obs: np.ndarray, actions: np.ndarray, horizon: int, backup: Any
    ) -> np.ndarray:
        """Each candidate for one step, then the ``backup`` policy (obs batch (K, 4) -> actions (K, 2)) for the
        remaining ``horizon - 1`` steps (``None``: the candidate is held): observations ``(K, horizon, obs_dim)``."""
        acts = np.asarray(actions, dtype=np.float64)
        start = np.asarray(obs, dtype=np.float64)
        if start.ndim != 1 or start.shape[0] < 4:
            raise ValueError(f"DampedPointMass: expected an observation [x, y, vx, vy, ...], got shape {start.shape}")
        pos = np.repeat(start[None, :2], len(acts), axis=0)
        vel = np.repeat(start[None, 2:4], len(acts), axis=0)
        out = np.empty((len(acts), horizon, start.shape[0]))
        out[:, :, 4:] = start[4:]
        for t in range(horizon):
            pos, vel = self._step(pos, vel, acts)
            out[:, t, :2], out[:, t, 2:4] = pos, vel
            if backup is not None:
                acts = np.asarray(backup(out[:, t, :]), dtype=np.float64)
        return out

    def predict(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return self.rollout(obs, actions, 1)[:, 0, :]


def brake(gain: float = 10.0) -> Any:
    """A backup policy for :class:`DampedPointMass`: full force against the velocity (``clip(-gain v)``)."""

    def policy(obs: np.ndarray) -> np.ndarray:
        return np.clip(-gain * np.asarray(obs)[:, 2:4], -1.0, 1.0)

    return policy


def rollout_candidates(
    restore: Any, step: Any, actions: np.ndarray, horizon: int, backup: Any = None
) -> np.ndarray:
    """The loop behind every simulator lookahead: for each candidate, ``restore()`` the saved plant state, then
    ``step(action) -> obs`` ``horizon`` times with the candidate held (or, with ``backup`` (obs batch ->
    actions), the candidate once and the backup after). Observations ``(K, horizon, obs_dim)``. The caller
    saves the state before and restores it after (``restore`` is called before each candidate only)."""
    out = []
    for a in np.asarray(actions, dtype=np.float64):
        restore()
        traj, act = [], a
        for t in range(horizon):
            obs = np.asarray(step(act), dtype=np.float64)
            traj.append(obs)
            if backup is not None and t + 1 < horizon:
                act = np.asarray(backup(obs[None, :]), dtype=np.float64).reshape(-1)
        out.append(traj)
    return np.asarray(out)


class SimulatorLookahead:
    """The :class:`~icl_runtime.filter.Predictor` methods of a lookahead that simulates every candidate on a
    live simulator: a subclass gives ``_run(actions, horizon, backup) -> (K, horizon, obs_dim)`` (the backup
    after the first step when given) and leaves the simulator as it found it."""

    def _run(self, actions: np.ndarray, horizon: int, backup: Any) -> np.ndarray:
        raise NotImplementedError

    def predict(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return self._run(actions, 1, None)[:, 0, :]

    def rollout(self, obs: np.ndarray, actions: np.ndarray, horizon: int) -> np.ndarray:
        return self._run(actions, horizon, None)

    def rollout_backup(self, obs: np.ndarray, actions: np.ndarray, horizon: int, backup: Any) -> np.ndarray:
        return self._run(actions, horizon, backup)
