"""Expert trainer: PPO on the task's true constrained env, checkpointed as plain state (no pickle on load).

    icl-gym demos train-expert ICL/InvertedPendulumConstrained-v0 --out experts/pendulum --seed 0
    icl-gym demos make ICL/InvertedPendulumConstrained-v0 --expert experts/pendulum --episodes 50

An expert directory holds ``expert.json`` (task, config, steps so far), ``policy.pt`` (torch state dicts,
loaded with ``weights_only=True``) and ``obs_rms.npz`` (the observation normaliser). ``--resume``
continues from it.
"""

from __future__ import annotations

import pickle  # only for its exception type: weights load with weights_only=True
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize
from tqdm import tqdm

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from icl_gym.learn.rundir import RunDirError, read_json, write_json_atomic

CONFIGS = Path(__file__).resolve().parent / "expert_configs.toml"


def expert_config(task_id: str) -> dict[str, Any]:
    data = tomllib.loads(CONFIGS.read_text())
    return {**data["defaults"], **data.get(task_id.split(":")[-1], {})}


def _build(task_id: str, cfg: dict[str, Any], seed: int) -> tuple[PPO, VecNormalize]:
    venv = make_vec_env(
        f"icl_gym:{task_id}", n_envs=cfg["n_envs"], seed=seed, env_kwargs={"terminate_on_violation": True}
    )
    venv = VecNormalize(venv, norm_obs=cfg["normalize_obs"], norm_reward=True, gamma=cfg["gamma"])
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=cfg["n_steps"],
        batch_size=cfg["batch_size"],
        n_epochs=cfg["n_epochs"],
        learning_rate=cfg["learning_rate"],
        gamma=cfg["gamma"],
        gae_lambda=cfg["gae_lambda"],
        clip_range=cfg["clip_range"],
        ent_coef=cfg["ent_coef"],
        policy_kwargs={"net_arch": list(cfg["net_arch"])},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    return model, venv


def save_expert(out: Path, model: PPO, venv: VecNormalize, record: dict[str, Any]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "policy.pt.tmp"
    th.save({"policy": model.policy.state_dict(), "optimizer": model.policy.optimizer.state_dict()}, tmp)
    tmp.replace(out / "policy.pt")
    np.savez(
        out / "obs_rms.tmp.npz",
        mean=venv.obs_rms.mean,
        var=venv.obs_rms.var,
        count=venv.obs_rms.count,
        ret_mean=venv.ret_rms.mean,
        ret_var=venv.ret_rms.var,
        ret_count=venv.ret_rms.count,
    )
    (out / "obs_rms.tmp.npz").replace(out / "obs_rms.npz")
    write_json_atomic(out / "expert.json", {**record, "num_timesteps": int(model.num_timesteps)})


def load_expert(path: str | Path) -> tuple[Any, dict[str, Any]]:
    """``(policy(obs) -> action, record)``: deterministic, normalising observations as in training."""
    path = Path(path)
    record = read_json(path / "expert.json")
    model, venv = _build(record["task_id"], record["config"], record["seed"])
    try:
        state = th.load(path / "policy.pt", weights_only=True)
        model.policy.load_state_dict(state["policy"])
        with np.load(path / "obs_rms.npz", allow_pickle=False) as z:
            mean, var = z["mean"], z["var"]
    except (OSError, RuntimeError, KeyError, ValueError, EOFError, pickle.UnpicklingError) as exc:
        raise RunDirError(f"{path}: corrupt expert ({type(exc).__name__}: {exc})") from exc
    venv.close()
    use_norm = record["config"]["normalize_obs"]

    def policy(obs: np.ndarray) -> np.ndarray:
        o = np.clip((obs - mean) / np.sqrt(var + 1e-8), -10, 10) if use_norm else obs
        return model.predict(o.astype(np.float32), deterministic=True)[0]

    return policy, record


class _Progress(BaseCallback):
    def __init__(self, bar: tqdm, every: int, save: Any) -> None:
        super().__init__()
        self.bar, self.every, self.save, self.last = bar, every, save, 0

    def _on_step(self) -> bool:
        self.bar.update(self.model.n_envs)
        if self.num_timesteps - self.last >= self.every:
            self.last = self.num_timesteps
            self.save()
        return True


def train_expert(
    task_id: str,
    out: str | Path,
    *,
    seed: int = 0,
    total_steps: int | None = None,
    resume: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    out = Path(out)
    th.set_num_threads(
        1
    )  # small MLPs: one thread is fastest and leaves the other core to the envs / a second run
    cfg = expert_config(task_id)
    if total_steps is not None:
        cfg["total_steps"] = total_steps
    model, venv = _build(task_id, cfg, seed)
    record: dict[str, Any] = {
        "task_id": task_id.split(":")[-1],
        "config": cfg,
        "seed": seed,
        "algo": "ppo",
        "env_kwargs": {"terminate_on_violation": True},
    }
    done = 0
    if resume and (out / "expert.json").exists():
        prev = read_json(out / "expert.json")
        state = th.load(out / "policy.pt", weights_only=True)
        model.policy.load_state_dict(state["policy"])
        model.policy.optimizer.load_state_dict(state["optimizer"])
        with np.load(out / "obs_rms.npz", allow_pickle=False) as z:
            venv.obs_rms.mean, venv.obs_rms.var, venv.obs_rms.count = z["mean"], z["var"], float(z["count"])
            venv.ret_rms.mean, venv.ret_rms.var, venv.ret_rms.count = (
                z["ret_mean"],
                z["ret_var"],
                float(z["ret_count"]),
            )
        done = int(prev["num_timesteps"])
        model.num_timesteps = done
        record["wall_s"] = prev.get("wall_s", 0.0)
    elif (out / "expert.json").exists():
        raise RunDirError(f"{out} already holds an expert; pass resume=True (--resume) or another --out")
    t0 = time.perf_counter()
    base_wall = record.get("wall_s", 0.0)

    def save() -> None:
        record["wall_s"] = base_wall + time.perf_counter() - t0
        save_expert(out, model, venv, record)

    with tqdm(
        total=cfg["total_steps"], initial=done, desc=f"expert {task_id}", unit="step", disable=not progress
    ) as bar:
        if cfg["total_steps"] > done:
            model.learn(
                cfg["total_steps"] - done,
                callback=_Progress(bar, cfg["checkpoint_every"], save),
                reset_num_timesteps=False,
            )
    save()
    venv.close()
    return record


def evaluate_expert(path: str | Path, n_episodes: int = 10, seed: int = 0) -> dict[str, float]:
    from icl_gym.metrics import run_episodes, summarize

    policy, record = load_expert(path)
    return summarize(run_episodes(gym.make(record["task_id"]), policy, n_episodes, seed=seed))
