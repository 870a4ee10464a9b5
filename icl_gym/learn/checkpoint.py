"""Exact checkpoints of a learner: each part declares its own state, one writer and one reader.

A checkpoint is a folder of three files: ``model.pt`` (tensors, loaded with ``weights_only=True``),
``replay.npz`` (arrays, ``allow_pickle=False``) and ``state.json`` (everything else). A :class:`Part` says what it
puts in each (:meth:`Part.state`) and takes it back (:meth:`Part.load`); the keys of all parts share one
namespace per file, so the format is the same flat one the learner has always written. Parts load in order:
the global RNGs last, after every other part has drawn whatever it draws while restoring.
"""

from __future__ import annotations

import pickle  # only for its exception type: tensors load with weights_only=True
import random
import shutil
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import mujoco
import numpy as np
import torch as th
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from icl_gym.learn.rundir import RunDir, RunDirError, read_json, write_json_atomic
from icl_gym.learn.sac import ICLSAC, CorrectedReplayBuffer


@dataclass
class PartState:
    """What one part checkpoints: tensors (model.pt), arrays (replay.npz) and JSON values (state.json)."""

    tensors: dict[str, Any] = field(default_factory=dict)
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    values: dict[str, Any] = field(default_factory=dict)


class Part(Protocol):
    def state(self) -> PartState: ...

    def load(self, saved: PartState) -> None: ...


REPLAY_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts", "true_costs")


class SacPart:
    """The forward learner: networks, optimisers, entropy coefficient, replay buffer and SB3's counters."""

    def __init__(self, model: ICLSAC) -> None:
        self.model = model

    def state(self) -> PartState:
        m, buf = self.model, self.model.replay_buffer
        assert isinstance(buf, CorrectedReplayBuffer)
        tensors = {
            "policy": m.policy.state_dict(),
            "actor_opt": m.actor.optimizer.state_dict(),
            "critic_opt": m.critic.optimizer.state_dict(),
            "log_ent_coef": m.log_ent_coef.detach().clone(),
            "ent_opt": m.ent_coef_optimizer.state_dict(),
        }
        if m.has_cost_critic_net:
            tensors.update(
                cost_critic=m.cost_critic.state_dict(),
                cost_critic_target=m.cost_critic_target.state_dict(),
                cost_critic_opt=m.cost_critic.optimizer.state_dict(),
            )
        n = buf.valid_size()
        arrays = {k: getattr(buf, k)[:n] for k in REPLAY_FIELDS}
        arrays.update(last_obs=m._last_obs, last_episode_starts=m._last_episode_starts)
        values = {
            "num_timesteps": m.num_timesteps,
            "n_updates": m._n_updates,
            "episode_num": m._episode_num,
            "buffer_pos": buf.pos,
            "buffer_full": buf.full,
            "ep_info_buffer": list(m.ep_info_buffer or []),
            "ep_success_buffer": list(m.ep_success_buffer or []),
        }
        return PartState(tensors, arrays, values)

    def load(self, saved: PartState) -> None:
        m, buf, t, v = self.model, self.model.replay_buffer, saved.tensors, saved.values
        assert isinstance(buf, CorrectedReplayBuffer)
        m.policy.load_state_dict(t["policy"])
        m.actor.optimizer.load_state_dict(t["actor_opt"])
        m.critic.optimizer.load_state_dict(t["critic_opt"])
        with th.no_grad():
            m.log_ent_coef.copy_(t["log_ent_coef"])
        m.ent_coef_optimizer.load_state_dict(t["ent_opt"])
        if m.has_cost_critic_net:
            m.cost_critic.load_state_dict(t["cost_critic"])
            m.cost_critic_target.load_state_dict(t["cost_critic_target"])
            m.cost_critic.optimizer.load_state_dict(t["cost_critic_opt"])
        n = len(saved.arrays["rewards"])
        for k in REPLAY_FIELDS:
            getattr(buf, k)[:n] = saved.arrays[k]
        buf.pos, buf.full = int(v["buffer_pos"]), bool(v["buffer_full"])
        m.num_timesteps, m._n_updates, m._episode_num = v["num_timesteps"], v["n_updates"], v["episode_num"]
        m._last_obs = saved.arrays["last_obs"]
        m._last_original_obs = None
        m._last_episode_starts = saved.arrays["last_episode_starts"]
        m.ep_info_buffer = deque(v["ep_info_buffer"], maxlen=m._stats_window_size)
        m.ep_success_buffer = deque(v["ep_success_buffer"], maxlen=m._stats_window_size)


class EnvPart:
    """The training env mid-episode: simulator state, its RNG, TimeLimit's and Monitor's counters, and the
    action space's RNG (SB3's warm-up samples from it)."""

    def __init__(self, venv: DummyVecEnv) -> None:
        self.venv = venv

    def state(self) -> PartState:
        return PartState(
            values={"env": _env_state(self.venv), "action_space_rng": self.venv.action_space.np_random.bit_generator.state}
        )

    def load(self, saved: PartState) -> None:
        self.venv.reset()
        _set_env_state(self.venv, saved.values["env"])
        self.venv.action_space.np_random.bit_generator.state = saved.values["action_space_rng"]


class GlobalRngPart:
    """numpy's, Python's and torch's global RNGs (loaded last)."""

    def state(self) -> PartState:
        np_state = np.random.get_state()
        py = random.getstate()
        return PartState(
            tensors={"torch_rng": th.get_rng_state()},
            values={
                "numpy_rng": [np_state[0], np_state[1].tolist(), *np_state[2:]],
                "python_rng": [py[0], list(py[1]), py[2]],
            },
        )

    def load(self, saved: PartState) -> None:
        nr, pr = saved.values["numpy_rng"], saved.values["python_rng"]
        np.random.set_state((nr[0], np.array(nr[1], dtype=np.uint32), *nr[2:]))
        random.setstate((pr[0], tuple(pr[1]), pr[2]))
        th.set_rng_state(saved.tensors["torch_rng"])


def write_checkpoint(run: RunDir, name: str, parts: list[Any]) -> Path:
    """Write every part's state to ``checkpoints/<name>`` (a temp folder renamed into place), point
    ``latest.json`` at it and remove older checkpoints this project wrote."""
    tmp = run.checkpoints / f".tmp_{name}"
    if tmp.exists() and run.is_own_checkpoint(tmp):
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True, exist_ok=True)
    merged = PartState()
    for part in parts:
        s = part.state()
        for mine, theirs in ((merged.tensors, s.tensors), (merged.arrays, s.arrays), (merged.values, s.values)):
            clash = set(mine) & set(theirs)
            if clash:
                raise ValueError(f"checkpoint parts write the same keys: {sorted(clash)}")
            mine.update(theirs)
    th.save(merged.tensors, tmp / "model.pt")
    np.savez(tmp / "replay.npz", **merged.arrays)
    write_json_atomic(tmp / "state.json", merged.values)
    final = run.checkpoints / name
    if final.exists():
        if not run.is_own_checkpoint(final):
            raise RunDirError(f"{final}: holds files this project did not write; not replacing it")
        shutil.rmtree(final)
    tmp.rename(final)
    write_json_atomic(run.checkpoints / "latest.json", {"name": name})
    for old in run.checkpoints.glob("epoch_*"):
        if old.name != name and run.is_own_checkpoint(old):  # never a folder holding other files
            shutil.rmtree(old)
    return final


def read_checkpoint(path: Path, parts: list[Any]) -> dict[str, Any]:
    """Give every part its state back from the checkpoint folder ``path``; returns ``state.json``'s values.
    A corrupt file or a checkpoint of another learner is a :class:`RunDirError`."""
    try:
        saved = PartState(
            tensors=th.load(path / "model.pt", weights_only=True),
            values=read_json(path / "state.json"),
        )
        with np.load(path / "replay.npz", allow_pickle=False) as z:
            saved.arrays = {k: z[k] for k in z.files}
    except (OSError, RuntimeError, ValueError, KeyError, EOFError, pickle.UnpicklingError) as exc:
        raise RunDirError(f"{path}: corrupt checkpoint ({type(exc).__name__}: {exc})") from exc
    for part in parts:
        try:
            part.load(saved)
        except (KeyError, RuntimeError, ValueError) as exc:
            raise RunDirError(f"{path}: checkpoint does not fit this learner ({type(exc).__name__}: {exc})") from exc
    return saved.values


def _find(env: Any, cls: type) -> Any:
    while True:
        if isinstance(env, cls):
            return env
        if not hasattr(env, "env"):
            return None
        env = env.env


def _env_state(venv: DummyVecEnv) -> dict[str, Any]:
    env = venv.envs[0]
    u = env.unwrapped
    sim: dict[str, Any]
    if hasattr(u, "get_sim_state"):  # a non-MuJoCo plant (the FMU tasks) keeps its own state
        sim = {"sim_state": u.get_sim_state()}
    else:
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        full = np.empty(mujoco.mj_stateSize(u.model, spec))
        mujoco.mj_getState(u.model, u.data, full, spec)
        sim = {"mujoco_state": full.tolist()}
    monitor = _find(env, Monitor)
    limit = _find(env, gym.wrappers.TimeLimit)
    return {
        **sim,
        "np_random": u.np_random.bit_generator.state,
        "elapsed_steps": limit._elapsed_steps if limit is not None else None,
        "monitor": {
            "rewards": list(monitor.rewards),
            "needs_reset": monitor.needs_reset,
            "total_steps": monitor.total_steps,
            "episode_returns": list(monitor.episode_returns),
            "episode_lengths": list(monitor.episode_lengths),
            "episode_times": list(monitor.episode_times),
        },
    }


def _set_env_state(venv: DummyVecEnv, state: dict[str, Any]) -> None:
    env = venv.envs[0]
    u = env.unwrapped
    if "sim_state" in state:
        u.set_sim_state(state["sim_state"])
    else:
        mujoco.mj_setState(u.model, u.data, np.array(state["mujoco_state"]), mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(u.model, u.data)
    u.np_random.bit_generator.state = state["np_random"]
    limit = _find(env, gym.wrappers.TimeLimit)
    if limit is not None:
        limit._elapsed_steps = state["elapsed_steps"]
    mon = _find(env, Monitor)
    ms = state["monitor"]
    mon.rewards, mon.needs_reset, mon.total_steps = list(ms["rewards"]), ms["needs_reset"], ms["total_steps"]
    mon.episode_returns, mon.episode_lengths = list(ms["episode_returns"]), list(ms["episode_lengths"])
    mon.episode_times = list(ms["episode_times"])
