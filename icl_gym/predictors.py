"""Lookahead predictors for the safety filter that need a simulator (kept out of the numpy-only runtime)."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np


class MujocoSnapshotPredictor:
    """One-step lookahead by simulating each candidate from a snapshot of the live MuJoCo state.

    It reads the simulator's current state (not ``obs``), steps ``frame_skip`` substeps per candidate through
    the env's own ``do_simulation``, reads ``_get_obs()``, and restores the snapshot: the env is left exactly
    as it was (tested).
    """

    def __init__(self, env: gym.Env) -> None:
        self.u = env.unwrapped
        if not hasattr(self.u, "do_simulation"):
            raise TypeError(f"MujocoSnapshotPredictor needs a MujocoEnv, got {type(self.u).__name__}")
        self.spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self.buf = np.empty(mujoco.mj_stateSize(self.u.model, self.spec))

    def predict(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        m, d = self.u.model, self.u.data
        mujoco.mj_getState(m, d, self.buf, self.spec)
        saved = self.buf.copy()
        out = []
        try:
            for a in np.asarray(actions, dtype=np.float64):
                mujoco.mj_setState(m, d, saved, self.spec)
                self.u.do_simulation(a, self.u.frame_skip)
                out.append(np.asarray(self.u._get_obs(), dtype=np.float64))
        finally:
            mujoco.mj_setState(m, d, saved, self.spec)
            mujoco.mj_forward(m, d)
        return np.asarray(out)
