"""Expert trainer: PPO, SAC or TQC on the task's true constrained env, checkpointed as plain state (no pickle on
load).

    icl-gym demos train-expert ICL/InvertedPendulumConstrained-v0 --out experts/pendulum --seed 0
    icl-gym demos make ICL/InvertedPendulumConstrained-v0 --expert experts/pendulum --episodes 50

An expert directory holds ``expert.json`` (task, config, steps so far), ``policy.pt`` (torch state dicts,
loaded with ``weights_only=True``) and ``obs_rms.npz`` (the observation normaliser). ``--resume``
continues from it, with the recipe recorded in ``expert.json`` (not today's default for the task). SAC and TQC
experts (``algo = "sac"`` / ``"tqc"``, TQC from sb3-contrib) save the policy, the optimisers and the entropy
coefficient in the committed checkpoint, and their replay buffer beside it in ``replay.npz`` (git-ignored: a
checkpoint stays small enough to commit). A resume on the same machine continues on the saved buffer; without it
(another machine, a stale or unreadable file) the buffer refills with ``learning_starts`` steps of the loaded
policy's own actions before updates continue.
``drop_obs`` lists observation indices the expert's policy does not read and ``clip_obs`` bounds others (global
positions grow without bound over an episode, which only hurts a policy network, but near a wall the policy must
see them); the saved policy applies the same transform.
"""

from __future__ import annotations

import math
import pickle  # only for its exception type: weights load with weights_only=True
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize
from tqdm import tqdm

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from icl_gym import atomic
from icl_gym.atomic import save_npz_atomic, save_torch_atomic, write_json_atomic
from icl_gym.demos.dataset import DemoError
from icl_gym.tasks.registry import canonical_task_id

CONFIGS = Path(__file__).resolve().parent / "expert_configs.toml"


class ExpertError(DemoError):
    """An expert folder is missing, corrupt, already holds an expert, or names an unknown algorithm."""


def read_json(path: Path) -> Any:
    return atomic.read_json(path, ExpertError, "expert file")


_DEFAULT_ALGO = {"algo": "ppo", "drop_obs": [], "clip_obs": [], "end_when_upside_down": False, "train_reward": "task"}
"""Recipe entries at the value they had before each existed (records written earlier resume with them)."""
OFF_POLICY = ("sac", "tqc")
"""The off-policy algorithms (entropy-regularised actor-critics; their replay buffer is saved beside the
checkpoint as ``replay.npz``, which is not committed)."""


def expert_config(task_id: str) -> dict[str, Any]:
    data = tomllib.loads(CONFIGS.read_text())
    return {**data["defaults"], **data.get(canonical_task_id(task_id), {})}


def _obs_transform(n_obs: int, cfg: dict[str, Any]) -> tuple[Any, int]:
    """What the expert's policy reads: the observation with ``drop_obs`` removed and ``clip_obs`` entries
    ``[index, low, high]`` clipped (a global position the policy must see near a wall, bounded elsewhere).
    Returns (transform or None for the identity, the transformed size)."""
    drop = {int(i) for i in cfg.get("drop_obs", [])}
    keep = np.array([i for i in range(n_obs) if i not in drop], dtype=np.int64)
    clips = [(int(i), float(lo), float(hi)) for i, lo, hi in cfg.get("clip_obs", [])]
    if len(keep) == n_obs and not clips:
        return None, n_obs

    def transform(o: np.ndarray) -> np.ndarray:
        o = np.array(o, dtype=np.float64, copy=True)
        for i, lo, hi in clips:
            o[..., i] = np.clip(o[..., i], lo, hi)
        return o[..., keep]

    return transform, len(keep)


class _EndWhenUpsideDown(gym.Wrapper):
    """Expert training only (recipe ``end_when_upside_down``): the episode ends when the root body's up axis points
    below the horizon. A task that never ends for health (the Blocked Ant) lets a policy lunge outwards, land on
    its back and collect the distance reward lying still (experts/ant-sac: on its back at 2-4 m from step ~100,
    return 1184-1917 against the paper's 8034); ending there costs every later step's reward. The task itself,
    the checkpoint evaluation and the demonstrations are unchanged."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        model = env.unwrapped.model  # type: ignore[attr-defined]
        if model.njnt == 0 or int(model.jnt_type[0]) != 0:  # mjJNT_FREE
            raise ExpertError(f"end_when_upside_down needs a free-floating root joint; {env.spec.id if env.spec else env} has none")

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        _, x, y, _ = self.env.unwrapped.data.qpos[3:7]  # type: ignore[attr-defined]
        if 1.0 - 2.0 * (x * x + y * y) < 0.0:  # the body z axis' world z component
            terminated, info = True, {**info, "ended_upside_down": True}
        return obs, float(reward), bool(terminated), bool(truncated), info


TRAIN_REWARDS = ("task", "radial_speed", "radial_speed_matched", "away_from_wall")
"""What an expert recipe trains on (``train_reward``): the task's own reward, or for a distance-rewarded task the
radial speed in its place (``_RadialSpeedReward``), as is or ``_matched``: scaled so that a steady outward run
earns on it what it earns on the task; or for a task paying the absolute forward speed beside a wall, the signed
speed away from the wall (``_AwayFromWallReward``). Evaluation and demonstrations always use the task's reward."""


class _RadialSpeedReward(gym.Wrapper):
    """Expert training only (recipe ``train_reward = "radial_speed"``): the distance-from-origin term of the
    Blocked Ant's reward is replaced by its rate of change, the speed away from the origin; the healthy, control
    and contact terms are kept, and a violating step keeps its reward of 0.

    Why: the task pays the distance itself on every step, so a state's value grows with the distance
    (about d / (1 - gamma)) while the policy reads positions clipped at 5 m, and with gamma = 0.99 the 500-step
    task's reward for early progress (a metre gained at step k is paid 500 - k times) is seen 100 steps deep.
    SAC on the task reward (experts/ant-sac) and TQC with ``end_when_upside_down`` (experts/ant-tqc) both stalled
    at 1390-1452 against the paper's 8034, i.e. ~0.15 m/s; the task return of a policy that runs outward at a
    steady v m/s is about 6262 v + 500 (minus its control cost), so the radial speed is the quantity to learn,
    and a potential-free, stationary one (Ant-v5's own forward reward, turned outward).

    ``matched``: the speed is scaled by ``dt (T + 1) / 2`` (12.5 for the 500-step Blocked Ant), so a steady run
    at v m/s earns ``dt T (T + 1) / 2 v`` on it as on the task (where a metre gained at step k is paid on every
    later step). Unscaled, the speed earns 12.5x less per metre than the task pays, against the same control
    cost: SAC on it (experts/ant-sac-radial, 320k steps) learned to stand (training return 390-450 of 500)."""

    def __init__(self, env: gym.Env, matched: bool = False) -> None:
        super().__init__(env)
        got = getattr(env.unwrapped, "reward_mode", None)
        if got != "distance":
            raise ExpertError(f"train_reward 'radial_speed' needs a distance-rewarded task (reward_mode 'distance'), got {got!r}")
        steps = env.spec.max_episode_steps if env.spec is not None else None
        if matched and not steps:
            raise ExpertError("train_reward 'radial_speed_matched' needs the task's episode length (max_episode_steps)")
        self.weight = float(env.unwrapped.dt) * (steps + 1) / 2.0 if matched else 1.0  # type: ignore[attr-defined, operator]
        self._d = 0.0

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._d = float(info["distance_from_origin"])
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        d, d_prev = float(info["distance_from_origin"]), self._d
        self._d = d
        if "reward_termination" in info:  # a violation: the task's step reward is 0 and stays 0
            return obs, float(reward), bool(terminated), bool(truncated), info
        speed = (d - d_prev) / float(self.env.unwrapped.dt)  # type: ignore[attr-defined]
        reward = float(reward) - float(info["reward_forward"]) + self.weight * speed
        return obs, reward, bool(terminated), bool(truncated), info


class _AwayFromWallReward(gym.Wrapper):
    """Expert training only (recipe ``train_reward = "away_from_wall"``): on a task that pays the absolute
    x-velocity (``reward_mode = "abs_forward"``) beside a wall in x (an ``x_position`` constraint), the forward
    term pays the velocity signed away from the wall instead (forward for a wall behind, ``below``; backward for a
    wall in front, ``above``); the healthy and control terms are kept and a violating step keeps its reward of 0.

    Why: walking towards the wall earns the same as walking away until the wall ends the episode, so the learner
    may first learn the way that is cut short. TQC on the task's reward (experts/walker2d-tqc, best 1178 at 360k
    steps, 204 at 660k) learned to walk backwards: its best checkpoint ends two of three episodes at x -2.0 and
    -4.1 (a violation), never forward. Away from the wall, the constrained task's reward and this one agree (the
    task's |v| is v there), so the optimum of the constrained task is unchanged. The expert is trained with the
    true constraint anyway (``terminate_on_violation``); this only tells it which side of the wall is open."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        u = env.unwrapped
        mode, spec = getattr(u, "reward_mode", None), getattr(u, "constraint", None)
        if mode != "abs_forward" or spec is None or spec.kind != "x_position":
            kind = None if spec is None else spec.kind
            raise ExpertError(
                "train_reward 'away_from_wall' needs an abs_forward task with an x_position constraint, "
                f"got reward_mode {mode!r} and constraint kind {kind!r}"
            )
        self.sign = 1.0 if spec.direction == "below" else -1.0

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if "reward_termination" in info:  # a violation: the task's step reward is 0 and stays 0
            return obs, float(reward), bool(terminated), bool(truncated), info
        paid = float(info["reward_forward"])  # the task's |w v|; w v has the sign of the x-velocity
        reward = float(reward) - paid + self.sign * math.copysign(paid, float(info["x_velocity"]))
        return obs, reward, bool(terminated), bool(truncated), info


def _make_env(task_id: str, cfg: dict[str, Any]) -> Any:
    env = gym.make(task_id, terminate_on_violation=True)
    train_reward = cfg.get("train_reward", "task")
    if train_reward not in TRAIN_REWARDS:
        raise ExpertError(f"expert train_reward: expected one of {list(TRAIN_REWARDS)}, got {train_reward!r}")
    if train_reward in ("radial_speed", "radial_speed_matched"):
        env = _RadialSpeedReward(env, matched=train_reward == "radial_speed_matched")
    if train_reward == "away_from_wall":
        env = _AwayFromWallReward(env)
    if cfg.get("end_when_upside_down", False):
        env = _EndWhenUpsideDown(env)
    box = env.observation_space
    transform, n = _obs_transform(box.shape[0], cfg)
    if transform is None:
        return env
    return gym.wrappers.TransformObservation(env, transform, gym.spaces.Box(-np.inf, np.inf, (n,), box.dtype))


def _build(task_id: str, cfg: dict[str, Any], seed: int) -> tuple[Any, VecNormalize]:
    venv = make_vec_env(lambda: _make_env(task_id, cfg), n_envs=cfg["n_envs"], seed=seed)
    venv = VecNormalize(
        venv, norm_obs=cfg["normalize_obs"], norm_reward=cfg["algo"] == "ppo", gamma=cfg["gamma"]
    )
    if not hasattr(venv, "obs_rms"):  # not normalising: an identity normaliser keeps one file layout
        from stable_baselines3.common.running_mean_std import RunningMeanStd

        venv.obs_rms = RunningMeanStd(shape=venv.observation_space.shape)
    common = dict(
        learning_rate=cfg["learning_rate"],
        batch_size=cfg["batch_size"],
        gamma=cfg["gamma"],
        policy_kwargs={"net_arch": list(cfg["net_arch"])},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    if cfg["algo"] in OFF_POLICY:
        kwargs = dict(common, buffer_size=cfg["buffer_size"], learning_starts=cfg["learning_starts"], tau=cfg["tau"])
        if cfg["algo"] == "tqc":  # sb3-contrib's Truncated Quantile Critics (Kuznetsov et al., ICML 2020)
            from sb3_contrib import TQC

            return TQC("MlpPolicy", venv, top_quantiles_to_drop_per_net=int(cfg.get("tqc_drop", 2)), **kwargs), venv
        return SAC("MlpPolicy", venv, **kwargs), venv
    if cfg["algo"] != "ppo":
        raise ExpertError(f"expert algo: expected one of ['ppo', 'sac', 'tqc'], got {cfg['algo']!r}")
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=cfg["n_steps"],
        n_epochs=cfg["n_epochs"],
        gae_lambda=cfg["gae_lambda"],
        clip_range=cfg["clip_range"],
        ent_coef=cfg["ent_coef"],
        **common,
    )
    return model, venv


def _off_policy(model: Any) -> bool:
    """SAC or TQC: actor, critic and entropy-coefficient optimisers, a replay buffer (saved beside, not committed)."""
    return hasattr(model, "log_ent_coef")


def _optimizers(model: Any) -> dict[str, Any]:
    """The optimisers a checkpoint keeps, by the key they are saved under."""
    if _off_policy(model):
        return {
            "actor_opt": model.actor.optimizer,
            "critic_opt": model.critic.optimizer,
            "ent_opt": model.ent_coef_optimizer,
        }
    return {"optimizer": model.policy.optimizer}


def _load_optimizer_states(model: Any, state: dict[str, Any]) -> None:
    for key, opt in _optimizers(model).items():
        opt.load_state_dict(state[key])
    if _off_policy(model):
        with th.no_grad():
            model.log_ent_coef.copy_(state["log_ent_coef"])


def save_expert(out: Path, model: Any, venv: VecNormalize, record: dict[str, Any]) -> None:
    state = {"policy": model.policy.state_dict(), **{k: o.state_dict() for k, o in _optimizers(model).items()}}
    if _off_policy(model):
        state["log_ent_coef"] = model.log_ent_coef.detach().clone()
    save_torch_atomic(state, out / "policy.pt")
    save_npz_atomic(
        out / "obs_rms.npz",
        mean=venv.obs_rms.mean,
        var=venv.obs_rms.var,
        count=venv.obs_rms.count,
        ret_mean=venv.ret_rms.mean,
        ret_var=venv.ret_rms.var,
        ret_count=venv.ret_rms.count,
    )
    if _off_policy(model):
        _save_replay(out, model)
    write_json_atomic(out / "expert.json", {**record, "num_timesteps": int(model.num_timesteps)})


REPLAY = "replay.npz"
"""An off-policy expert's replay buffer beside its checkpoint (kept out of git: 100-200 MB at 500k steps), so a
resume on the same machine continues on the whole buffer instead of a refill (``_refill_replay``)."""
_REPLAY_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def _save_replay(out: Path, model: Any) -> None:
    buf = model.replay_buffer
    n = buf.buffer_size if buf.full else buf.pos
    arrays = {k: getattr(buf, k)[:n] for k in _REPLAY_FIELDS}
    save_npz_atomic(out / REPLAY, pos=buf.pos, full=buf.full, num_timesteps=int(model.num_timesteps), **arrays)


def _load_replay(out: Path, model: Any) -> str | None:
    """Load ``out/replay.npz`` into the model's buffer when it belongs to the checkpoint just loaded (same step
    count and shapes); returns why not otherwise (the caller refills instead)."""
    path = out / REPLAY
    if not path.exists():
        return "no saved replay buffer"
    buf = model.replay_buffer
    try:
        with np.load(path, allow_pickle=False) as z:
            if int(z["num_timesteps"]) != int(model.num_timesteps):
                return f"the saved replay buffer is from step {int(z['num_timesteps'])}, the checkpoint from {model.num_timesteps}"
            arrays = {k: z[k] for k in _REPLAY_FIELDS}
            pos, full = int(z["pos"]), bool(z["full"])
    except (OSError, KeyError, ValueError, EOFError) as exc:
        return f"unreadable replay buffer ({type(exc).__name__}: {exc})"
    n = len(arrays["observations"])
    for k, a in arrays.items():
        want = getattr(buf, k)
        if len(a) != n or n > buf.buffer_size or a.shape[1:] != want.shape[1:]:
            return f"replay buffer field {k}: shape {a.shape}, this recipe's buffer holds {want.shape}"
    for k, a in arrays.items():
        getattr(buf, k)[:n] = a
    buf.pos, buf.full = pos % buf.buffer_size, full
    return None


def load_expert(path: str | Path) -> tuple[Any, dict[str, Any]]:
    """``(policy(obs) -> action, record)``: deterministic, normalising observations as in training."""
    path = Path(path)
    record = read_json(path / "expert.json")
    record["config"] = {**_DEFAULT_ALGO, **record["config"]}
    model, venv = _build(record["task_id"], record["config"], record["seed"])
    transform, _ = _obs_transform(gym.make(record["task_id"]).observation_space.shape[0], record["config"])
    try:
        state = th.load(path / "policy.pt", weights_only=True)
        model.policy.load_state_dict(state["policy"])
        with np.load(path / "obs_rms.npz", allow_pickle=False) as z:
            mean, var = z["mean"], z["var"]
    except (OSError, RuntimeError, KeyError, ValueError, EOFError, pickle.UnpicklingError) as exc:
        raise ExpertError(f"{path}: corrupt expert ({type(exc).__name__}: {exc})") from exc
    venv.close()
    use_norm = record["config"]["normalize_obs"]

    def policy(obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs) if transform is None else transform(np.asarray(obs))
        o = np.clip((obs - mean) / np.sqrt(var + 1e-8), -10, 10) if use_norm else obs
        return model.predict(o.astype(np.float32), deterministic=True)[0]

    return policy, record


class _Progress(BaseCallback):
    def __init__(self, bar: tqdm, every: int, save: Any, start: int = 0) -> None:
        super().__init__()
        self.bar, self.every, self.save, self.last = bar, every, save, start  # start: the resumed step count

    def _on_step(self) -> bool:
        self.bar.update(self.model.n_envs)
        if self.model.ep_info_buffer and self.num_timesteps % 1000 < self.model.n_envs:
            self.bar.set_postfix(ep_return=f"{np.mean([e['r'] for e in self.model.ep_info_buffer]):.0f}")
        if self.num_timesteps - self.last >= self.every:
            self.last = self.num_timesteps
            self.save()
        return True


def _refill_replay(model: Any, steps: int, callback: BaseCallback) -> int:
    """After a resume without the run's saved replay buffer (``REPLAY``: not committed): collect ``steps`` transitions with the loaded
    policy's own stochastic actions and no updates, then continue training on them.

    SB3's warm-up (``learning_starts``) would take uniform-random actions instead, and training on a buffer of
    random-action data only made a Walker2d expert fall from 1040 to 490 over the next 80k steps (the committed
    300k checkpoint, resumed on 2026-12-14 before this change).
    """
    learning_starts, gradient_steps = model.learning_starts, model.gradient_steps
    model.learning_starts, model.gradient_steps = 0, 0  # policy actions (not random), and no gradient step
    try:
        model.learn(steps, callback=callback, reset_num_timesteps=False)
    finally:
        model.learning_starts, model.gradient_steps = learning_starts, gradient_steps
    return steps


BEST = "best"
"""The subfolder holding the best checkpoint so far (an expert folder itself: ``load_expert(out / "best")``)."""


def _keep_best(out: Path, record: dict[str, Any], n_episodes: int, steps: int) -> None:
    """Evaluate the checkpoint just written (``n_episodes`` deterministic episodes on the task's env, where a
    violation ends the feasible return) and copy it to ``out/best`` when it beats the best so far. SAC's returns
    swing between checkpoints (a Walker2d expert went from 1040 to 673 over 60k steps), and the demonstrations
    should come from the best policy seen, not the last."""
    if record.get("last_eval", {}).get("num_timesteps") == steps:  # this checkpoint was evaluated already
        return
    score = evaluate_expert(out, n_episodes=n_episodes)["feasible_return_mean"]
    best = record.get("best")
    record["last_eval"] = {"num_timesteps": steps, "feasible_return_mean": score, "episodes": n_episodes}
    if best is not None and score <= best["feasible_return_mean"] and (out / BEST / "policy.pt").exists():
        return
    tmp = out / f".{BEST}.tmp"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    for name in ("policy.pt", "obs_rms.npz", "expert.json"):
        shutil.copy2(out / name, tmp / name)
    if (out / BEST).exists():
        shutil.rmtree(out / BEST)
    tmp.rename(out / BEST)
    record["best"] = dict(record["last_eval"])


def _resume(out: Path, model: Any, venv: VecNormalize) -> tuple[int, float, dict[str, Any]]:
    """Load an expert checkpoint (policy, optimisers, alpha, normalisers) into ``model`` / ``venv``; returns its
    step count, the wall time spent so far and its record."""
    prev = read_json(out / "expert.json")
    try:
        state = th.load(out / "policy.pt", weights_only=True)
        model.policy.load_state_dict(state["policy"])
        _load_optimizer_states(model, state)
        with np.load(out / "obs_rms.npz", allow_pickle=False) as z:
            venv.obs_rms.mean, venv.obs_rms.var, venv.obs_rms.count = z["mean"], z["var"], float(z["count"])
            venv.ret_rms.mean, venv.ret_rms.var = z["ret_mean"], z["ret_var"]
            venv.ret_rms.count = float(z["ret_count"])
    except (OSError, RuntimeError, KeyError, ValueError, EOFError, pickle.UnpicklingError) as exc:
        raise ExpertError(f"{out}: corrupt expert checkpoint ({type(exc).__name__}: {exc})") from exc
    model.num_timesteps = int(prev["num_timesteps"])
    return model.num_timesteps, float(prev.get("wall_s", 0.0)), prev


def train_expert(
    task_id: str,
    out: str | Path,
    *,
    seed: int = 0,
    total_steps: int | None = None,
    resume: bool = False,
    progress: bool = True,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Train (or with ``resume`` continue) the task's expert recipe; ``overrides`` replace config entries."""
    out = Path(out)
    th.set_num_threads(1)  # small MLPs: one thread is fastest and leaves the other core to a second run
    base = expert_config(task_id)
    if resume and (out / "expert.json").exists():  # the recipe it was started with, not today's default
        base = {**base, **_DEFAULT_ALGO, **read_json(out / "expert.json")["config"]}
    cfg = {**base, **(overrides or {})}
    if total_steps is not None:
        cfg["total_steps"] = total_steps
    model, venv = _build(task_id, cfg, seed)
    record: dict[str, Any] = {
        "task_id": canonical_task_id(task_id),
        "config": cfg,
        "seed": seed,
        "algo": cfg["algo"],
        "env_kwargs": {"terminate_on_violation": True},
    }
    done = 0
    if resume and (out / "expert.json").exists():
        done, record["wall_s"], prev = _resume(out, model, venv)
        record.update({k: prev[k] for k in ("best", "last_eval") if k in prev})
    elif (out / "expert.json").exists():
        raise ExpertError(f"{out} already holds an expert; pass resume=True (--resume) or another --out")
    t0 = time.perf_counter()
    base_wall = record.get("wall_s", 0.0)

    def save() -> None:
        record["wall_s"] = base_wall + time.perf_counter() - t0
        save_expert(out, model, venv, record)
        if cfg.get("best_eval_episodes", 0) > 0:
            _keep_best(out, record, int(cfg["best_eval_episodes"]), int(model.num_timesteps))
            write_json_atomic(out / "expert.json", {**record, "num_timesteps": int(model.num_timesteps)})

    with tqdm(
        total=cfg["total_steps"], initial=done, desc=f"expert {task_id}", unit="step", disable=not progress
    ) as bar:
        progress_cb = _Progress(bar, cfg["checkpoint_every"], save, start=done)
        why_not = _load_replay(out, model) if done and _off_policy(model) else None  # None: nothing to refill
        if why_not is not None and cfg["total_steps"] > done:
            tqdm.write(f"expert {task_id}: {why_not}; refilling {cfg['learning_starts']} steps with the policy")
            done += _refill_replay(model, min(int(cfg["learning_starts"]), cfg["total_steps"] - done), progress_cb)
        if cfg["total_steps"] > done:
            model.learn(cfg["total_steps"] - done, callback=progress_cb, reset_num_timesteps=False)
    save()
    venv.close()
    return record


def evaluate_expert(path: str | Path, n_episodes: int = 10, seed: int = 0) -> dict[str, float]:
    from icl_gym.metrics import run_episodes, summarize

    policy, record = load_expert(path)
    return summarize(run_episodes(gym.make(record["task_id"]), policy, n_episodes, seed=seed))
