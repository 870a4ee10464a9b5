"""Lookahead predictors for the safety filter that need a simulator (kept out of the numpy-only runtime)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from icl_runtime.plants import DampedPointMass, SimulatorLookahead, rollout_candidates


def _from_snapshot(
    u: Any, spec: Any, buf: np.ndarray, step: Any, actions: np.ndarray, horizon: int, backup: Any
) -> np.ndarray:
    """:func:`icl_runtime.plants.rollout_candidates` from a snapshot of the live MuJoCo state (``spec``),
    restored before each candidate and after the last."""
    m, d = u.model, u.data
    mujoco.mj_getState(m, d, buf, spec)
    saved = buf.copy()

    def restore() -> None:
        mujoco.mj_setState(m, d, saved, spec)
        mujoco.mj_forward(m, d)

    try:
        return rollout_candidates(restore, step, actions, horizon, backup)
    finally:
        restore()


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
        return self.rollout(obs, actions, 1)[:, 0, :]

    def rollout(self, obs: np.ndarray, actions: np.ndarray, horizon: int) -> np.ndarray:
        """Each candidate held for ``horizon`` env steps: observations ``(K, horizon, obs_dim)`` (a Python loop
        over candidates: the general fallback of :class:`MujocoRolloutPredictor`)."""
        def step(a: np.ndarray) -> np.ndarray:
            self.u.do_simulation(a, self.u.frame_skip)
            return np.asarray(self.u._get_obs(), dtype=np.float64)

        return _from_snapshot(self.u, self.spec, self.buf, step, actions, horizon, None)


class MujocoRolloutPredictor:
    """Lookahead over a horizon, all candidates in one batched C call (``mujoco.rollout``), no Python loop.

    Each candidate action is held for ``horizon`` env steps (``frame_skip`` substeps each) from the live
    simulator state; :meth:`rollout` returns the observation after every env step, ``(K, horizon, obs_dim)``.
    Needs a task whose observation is ``[qpos, qvel]`` (checked on construction against the env's own
    ``_get_obs`` after a real step); the env is never modified.
    """

    def __init__(self, env: gym.Env) -> None:
        from mujoco import rollout as _rollout

        self._rollout = _rollout
        self.u = env.unwrapped
        if not hasattr(self.u, "do_simulation"):
            raise TypeError(f"MujocoRolloutPredictor needs a MujocoEnv, got {type(self.u).__name__}")
        m = self.u.model
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.nstate = mujoco.mj_stateSize(m, self.spec)
        self.nq, self.nv, self.frame_skip = int(m.nq), int(m.nv), int(self.u.frame_skip)
        self.buf = np.empty(self.nstate)
        self._data = [mujoco.MjData(m)]
        self._check_layout(env)

    def _check_layout(self, env: gym.Env) -> None:
        m, d = self.u.model, self.u.data
        saved = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION))
        mujoco.mj_getState(m, d, saved, mujoco.mjtState.mjSTATE_INTEGRATION)
        try:
            obs = np.asarray(self.u._get_obs(), dtype=np.float64)
            if obs.shape != (self.nq + self.nv,) or not np.allclose(obs, np.concatenate([d.qpos, d.qvel])):
                raise TypeError(
                    f"MujocoRolloutPredictor needs an observation equal to [qpos, qvel] "
                    f"({self.nq} + {self.nv}); {type(self.u).__name__}'s is not: use MujocoSnapshotPredictor"
                )
            a = np.zeros(m.nu)
            batched = self.rollout(obs, a[None, :], 1)[0, 0]
            self.u.do_simulation(a, self.frame_skip)
            ref = np.asarray(self.u._get_obs(), dtype=np.float64)
            if not np.allclose(batched, ref, atol=1e-8):
                raise TypeError(f"batched rollout and env step disagree on {type(self.u).__name__}")
        finally:
            mujoco.mj_setState(m, d, saved, mujoco.mjtState.mjSTATE_INTEGRATION)
            mujoco.mj_forward(m, d)

    def rollout(self, obs: np.ndarray, actions: np.ndarray, horizon: int) -> np.ndarray:
        m, d = self.u.model, self.u.data
        mujoco.mj_getState(m, d, self.buf, self.spec)
        acts = np.asarray(actions, dtype=np.float64)
        ctrl = np.repeat(acts[:, None, :], horizon * self.frame_skip, axis=1)
        states, _ = self._rollout.rollout(m, self._data, self.buf[None, :], ctrl)
        return self._obs(states[:, self.frame_skip - 1 :: self.frame_skip, :])  # after each env step

    def _obs(self, states: np.ndarray) -> np.ndarray:
        """``[qpos, qvel]`` from mjSTATE_FULLPHYSICS rows (time, qpos, qvel, ...: contiguous after time)."""
        return states[..., 1 : 1 + self.nq + self.nv]

    def rollout_backup(self, obs: np.ndarray, actions: np.ndarray, horizon: int, backup: Any) -> np.ndarray:
        """Each candidate for one env step, then ``backup`` (obs batch -> actions) for ``horizon - 1``: still
        one batched call per env step over all candidates."""
        m, d = self.u.model, self.u.data
        mujoco.mj_getState(m, d, self.buf, self.spec)
        acts = np.asarray(actions, dtype=np.float64)
        state = np.repeat(self.buf[None, :], len(acts), axis=0)
        out = np.empty((len(acts), horizon, self.nq + self.nv))
        for t in range(horizon):
            ctrl = np.repeat(acts[:, None, :], self.frame_skip, axis=1)
            states, _ = self._rollout.rollout(m, self._data, state, ctrl)
            state = states[:, -1, :]
            out[:, t, :] = self._obs(state)
            acts = np.asarray(backup(out[:, t, :]), dtype=np.float64)
        return out

    def predict(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return self.rollout(obs, actions, 1)[:, 0, :]


class StepSnapshotPredictor(SimulatorLookahead):
    """Lookahead for MuJoCo envs that do not expose ``do_simulation`` (gymnasium-robotics' mazes and Fetch arms):
    each candidate is played through the unwrapped env's own ``step`` from a snapshot of the full integration
    state (``mjSTATE_INTEGRATION``: qpos, qvel, act, mocap pose, time), which is restored afterwards.

    Valid for envs whose ``step`` changes nothing but the simulator state (true of the ``ICL/PointMaze*`` and
    ``ICL/FetchReach*`` tasks: fixed goals, no step counters inside the unwrapped env); a Python loop over
    candidates, so ``K x horizon`` env steps per call."""

    def __init__(self, env: gym.Env) -> None:
        self.u = env.unwrapped
        if not (hasattr(self.u, "model") and hasattr(self.u, "data")):
            raise TypeError(f"StepSnapshotPredictor needs a MuJoCo env (model, data), got {type(self.u).__name__}")
        self.spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self.buf = np.empty(mujoco.mj_stateSize(self.u.model, self.spec))

    def _run(self, actions: np.ndarray, horizon: int, backup: Any) -> np.ndarray:
        return _from_snapshot(self.u, self.spec, self.buf, lambda a: self.u.step(a)[0], actions, horizon, backup)


def mujoco_predictor(env: gym.Env) -> MujocoRolloutPredictor | MujocoSnapshotPredictor | StepSnapshotPredictor:
    """The batched predictor where the task's observation allows it, else the snapshot loop; for MuJoCo envs
    without ``do_simulation`` (gymnasium-robotics), the env's own step from a snapshot."""
    if not hasattr(env.unwrapped, "do_simulation"):
        return StepSnapshotPredictor(env)
    try:
        return MujocoRolloutPredictor(env)
    except TypeError:
        return MujocoSnapshotPredictor(env)


def point_mass_predictor(env: gym.Env) -> DampedPointMass:
    """The 2-D task's exact analytic model (numpy only), with mass, motor gear and damping read from the env's
    MuJoCo model: as accurate as the simulator there, and ~100x cheaper than stepping it per candidate."""
    u = env.unwrapped
    if type(u).__name__ != "PointNavConstrained":
        raise TypeError(f"point_mass_predictor is the ICL/PointNav* plant model, got {type(u).__name__}")
    m = u.model
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "agent")
    return DampedPointMass(
        mass=float(m.body_mass[body]),
        gear=float(m.actuator_gear[0, 0]),
        damping=float(m.dof_damping[0]),
        dt=float(u.dt),
    )
