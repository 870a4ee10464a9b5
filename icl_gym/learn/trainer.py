"""Constraint inference as inverse RL (Hugessen et al., NeurIPS 2024) on stable-baselines3 SAC.

Read top to bottom: :class:`ConstraintLearner` builds SAC on the task's env (the policy sees
``r - lambda c(s, a)`` through :class:`~icl_gym.learn.sac.CorrectedReplayBuffer`), then alternates

1. one *policy epoch* of ``epoch_steps`` env steps (one SAC gradient step per env step),
2. a deterministic *evaluation* (feasible return, violation rate; also the learner's samples),
3. the *constraint step(s)*: ``min_c E_expert[c] - E_learner[c] + beta E_expert[c^2]`` (or the three-level
   baseline's feasibility step and dual ascent on lambda),
4. *policy reset* of the last layers, a CSV / TensorBoard row, and a checkpoint from which ``resume`` continues
   exactly (same next epoch as an uninterrupted run).
"""

from __future__ import annotations

import csv
import logging
import random
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.vec_env import DummyVecEnv
from tqdm import tqdm

import icl_gym
from icl_gym.demos.dataset import DemoDataset, check_fits_task
from icl_gym.learn.checkpoint import (
    EnvPart,
    GlobalRngPart,
    PartState,
    SacPart,
    read_checkpoint,
    write_checkpoint,
)
from icl_gym.learn.config import ConfigError, LearnerConfig, config_diff, flatten, with_recorded_defaults
from icl_gym.learn.cost_net import CostNet, feasibility_loss, irl_constraint_loss
from icl_gym.learn.recovery import (
    ExpertReturnModel,
    RecoveryError,
    RecoverySettings,
    Trajectories,
    counterfactual_rollouts,
    episodes_from_flat,
    episodes_from_lengths,
    fit_feasibility,
)
from icl_gym.learn.rundir import (
    RunDir,
    RunDirError,
    box_record,
    read_json,
    remove_stale_temps,
    save_npz_atomic,
    save_torch_atomic,
    write_json_atomic,
)
from icl_gym.learn.sac import ICLSAC, CorrectedReplayBuffer
from icl_gym.metrics import EpisodeAccumulator, normalised_return, roc_auc, summarize
from icl_gym.tasks.registry import canonical_task_id
from icl_gym.tasks.state import obs_restorable

log = logging.getLogger(__name__)
EVAL_SEED_BASE = 10_000
SELECT_SEED_BASE = EVAL_SEED_BASE * 20
"""``loop.select = "best"``: the seeds of the end's re-scoring episodes (the final evaluation uses 10x the base)."""
DIAG_WINDOW = (
    5000  # recent replay transitions in the cost-vs-true-label diagnostic (fixed, config-independent)
)
PROGRESS_COLUMNS = [
    "epoch",
    "env_steps",
    "constraint_active",
    "penalty_weight",
    "eval_return",
    "eval_feasible_return",
    "eval_violation_rate",
    "eval_cost_per_step",
    "cost_expert_mean",
    "cost_learner_mean",
    "constraint_loss",
    "absorbing_cost",
    "learner_termination_share",
    "cost_auc_vs_true",
    "train_true_violation_rate",
    "wall_s",
]


def build_cost_net(cfg: LearnerConfig, obs_dim: int, act_dim: int, demos: DemoDataset | None) -> CostNet:
    mean = std = None
    if cfg.cost.normalize_input and demos is not None:
        idx = list(range(obs_dim)) if cfg.cost.obs_features is None else list(cfg.cost.obs_features)
        x = demos.observations[:, idx]
        if cfg.cost.use_action:
            x = np.concatenate([x, demos.actions], axis=1)
        mean, std = x.mean(axis=0), x.std(axis=0) + 1e-3 * (np.abs(x).max(axis=0) + 1.0)
    return CostNet(
        obs_dim=obs_dim,
        act_dim=act_dim,
        obs_features=cfg.cost.obs_features,
        use_action=cfg.cost.use_action,
        hidden=cfg.cost.hidden,
        head=cfg.cost.head,
        batch_norm=cfg.cost.batch_norm,
        input_mean=mean,
        input_std=std,
        absorbing=cfg.cost.absorbing,
    )


def termination_share(n_terminations: int, n_samples: int) -> float:
    """The absorbing state's share of a side's samples: one visit per termination (as in DAC)."""
    return n_terminations / max(1, n_samples + n_terminations)


def constraint_update(
    net: CostNet,
    opt: th.optim.Optimizer,
    cfg: LearnerConfig,
    expert: tuple[np.ndarray, np.ndarray],
    learner: tuple[np.ndarray, np.ndarray],
    rng: np.random.Generator,
    shares: tuple[float, float] | None = None,
) -> float:
    """``cfg.constraint.steps`` Adam steps on batches of ``cfg.constraint.batch`` expert and learner samples.

    ``shares``: the absorbing state's share of the expert's and the learner's samples (nets built with
    ``absorbing``; see :func:`termination_share`)."""
    if not net.absorbing:
        shares = None
    net.train()
    loss_value = float("nan")
    for _ in range(cfg.constraint.steps):
        ie = rng.integers(0, len(expert[0]), cfg.constraint.batch)
        il = rng.integers(0, len(learner[0]), cfg.constraint.batch)
        oe, ae = th.as_tensor(expert[0][ie]), th.as_tensor(expert[1][ie])
        ol, al = th.as_tensor(learner[0][il]), th.as_tensor(learner[1][il])
        if cfg.three_level:
            loss = feasibility_loss(net, oe, ae, ol, al, shares)
        else:
            absorbing = None if shares is None else (net.absorbing_cost(), *shares)
            loss = irl_constraint_loss(net(oe, ae), net(ol, al), cfg.constraint.l2_coef, cfg.constraint.l2_learner_coef, absorbing)
        opt.zero_grad()
        loss.backward()
        opt.step()
        loss_value = float(loss.item())
    net.eval()
    return loss_value


class ConstraintLearner:
    """Learn c(s, a) for ``task_id`` from ``demos``; writes everything under ``run_dir`` (see rundir.py)."""

    def __init__(
        self,
        *,
        task_id: str,
        demos: DemoDataset,
        config: LearnerConfig,
        run_dir: str | Path,
        progress: bool = True,
    ) -> None:
        self.task_id = canonical_task_id(task_id)
        check_fits_task(demos, self.task_id)
        self.demos, self.cfg, self.run = demos, config, RunDir(run_dir)
        self.show_progress = progress
        self._build()

    # -- construction --------------------------------------------------------------------------------------
    def _build(self) -> None:
        cfg = self.cfg
        th.set_num_threads(cfg.torch_threads)
        random.seed(cfg.seed)
        np.random.seed(cfg.seed)
        th.manual_seed(cfg.seed)
        self.venv = DummyVecEnv([lambda: Monitor(gym.make(self.task_id))])
        self.model = self._make_sac()
        obs_dim = self.venv.observation_space.shape[0]
        act_dim = self.venv.action_space.shape[0]
        self.cost_net = build_cost_net(cfg, obs_dim, act_dim, self.demos)
        self.cost_net.eval()
        self.cost_opt = th.optim.Adam(
            self.cost_net.parameters(), lr=cfg.constraint.lr, weight_decay=cfg.constraint.weight_decay
        )
        self.reward_rms = RunningMeanStd(shape=())
        self.penalty = 0.0  # lambda in force this epoch (0 during warm start)
        self.lagrange = 0.0  # the three-level baseline's learned multiplier
        self.epoch = 0
        # the epoch the constraint switches on: fixed, or decided when the blind policy out-earns the demonstrator
        self.warm_end: int | None = None if cfg.loop.warm_start_until_margin is not None else self._fixed_warm_end()
        self.rng = np.random.default_rng(cfg.seed + 1)
        buf: CorrectedReplayBuffer = self.model.replay_buffer  # type: ignore[assignment]
        buf.reward_transform = self._corrected_reward
        self.model.cost_fn = self._cost_column
        if cfg.cost.absorbing:
            self.model.terminal_cost = self._terminal_value
        self._expert_facts()
        feats = cfg.recovery.obs_features
        obs_dim = int(self.model.observation_space.shape[0])  # type: ignore[index]
        if feats is not None and max(feats) >= obs_dim:
            raise ConfigError(
                f"recovery.obs_features: expected indices in [0, {obs_dim}) for {self.task_id}, got {list(feats)}"
            )
        self.branch_env = None
        if cfg.recovery.mode != "none" and cfg.recovery.branches + cfg.recovery.start_branches > 0:
            self.branch_env = gym.make(self.task_id)
            if not obs_restorable(self.branch_env):
                raise RecoveryError(
                    f"counterfactual recovery restores demonstration states from observations, which needs an "
                    f"observation that is the full state (MuJoCo: [qpos, qvel]) or an env with restore_obs; "
                    f"{self.task_id} has neither"
                )
            if cfg.recovery.blind == "planner":
                from icl_gym.learn.planner import PlannerError, RewardPlanner

                try:
                    RewardPlanner(self.branch_env)
                except PlannerError as e:
                    raise ConfigError(f"recovery.blind='planner' on {self.task_id}: {e}") from e
        self.evidence_steps = 0  # env steps spent on counterfactual continuations (counted in the totals)
        self.shaping_net: CostNet | None = None  # recovery.penalty: the recovered set the policy also pays for
        self.shaping_scale = 0.0
        self.shaping_threshold = float("inf")  # recovery.penalty_form = "set": the fit's calibrated threshold
        self.wall_s = 0.0  # training wall time over every slice of the run, to the last epoch (checkpointed)
        self.candidates: list[Candidate] = []  # loop.select = "best": the best-scoring epochs' policies
        if cfg.sac.expert_in_replay:
            self._seed_replay_with_demos()
        if cfg.sac.demo_sampling > 0:
            self._sample_demonstrations(cfg.sac.demo_sampling)

    def _fixed_warm_end(self) -> int:
        return min(self.cfg.loop.warm_start_epochs, self.cfg.n_epochs) if self.cfg.loop.warm_start else 0

    def _warm_start_over(self, stats: dict[str, float]) -> bool:
        """After this epoch's evaluation, with an adaptive warm start: has the blind policy out-earned the
        demonstrator by the margin (after the minimum length), or reached the cap?"""
        cfg = self.cfg
        done = self.epoch + 1
        if done < cfg.loop.warm_start_epochs:
            return False
        cap = cfg.loop.warm_start_max_epochs or max(cfg.loop.warm_start_epochs, cfg.n_epochs // 2)
        expert = float(self.demos.metadata["expert_return_mean"])
        target = expert + float(cfg.loop.warm_start_until_margin or 0.0) * abs(expert)
        return stats["return_mean"] > target or done >= min(cap, cfg.n_epochs)

    def _make_sac(self) -> ICLSAC:
        """SB3 SAC on the task's env, one gradient step per env step, fed the corrected reward."""
        cfg = self.cfg
        return ICLSAC(
            "MlpPolicy",
            self.venv,
            learning_rate=cfg.sac.lr,
            buffer_size=cfg.sac.buffer_size,
            learning_starts=cfg.sac.learning_starts,
            batch_size=cfg.sac.batch,
            tau=cfg.sac.tau,
            gamma=cfg.sac.gamma,
            train_freq=1,
            gradient_steps=cfg.sac.utd,
            policy_kwargs={"net_arch": list(cfg.sac.net)},
            replay_buffer_class=CorrectedReplayBuffer,
            seed=cfg.seed,
            device="cpu",
            verbose=0,
            separate_critics=cfg.sac.separate_critics,
            cost_critic_entropy=cfg.sac.cost_critic_entropy,
            fast_update=cfg.sac.fast_update,
            cost_critic_arch=None if cfg.sac.cost_critic_net is None else list(cfg.sac.cost_critic_net),
            shared_cost_critic=cfg.sac.separate_critics and cfg.sac.shared_cost_critic,
            cost_critics=cfg.sac.cost_critics,
            policy_delay=cfg.sac.policy_delay,
            precision=cfg.sac.precision,
            critic_layer_norm=cfg.sac.critic_layer_norm,
            ent_lr=cfg.sac.ent_lr,
        )

    def _expert_facts(self) -> None:
        """What the constraint step and the recovery need to know of the demonstrations: the share of their
        steps that end an episode before the time limit, their episodes, and a model of their returns."""
        limit = gym.spec(self.task_id).max_episode_steps
        n_term = int((self.demos.episode_lengths < limit).sum()) if limit else 0  # ended before the time limit
        self.expert_termination_share = termination_share(n_term, len(self.demos))
        d = self.demos
        self.expert_tr = episodes_from_lengths(d.observations, d.actions, d.rewards, d.episode_lengths)
        self.expert_returns = ExpertReturnModel.fit(self.expert_tr)

    def _seed_replay_with_demos(self) -> None:
        buf: CorrectedReplayBuffer = self.model.replay_buffer  # type: ignore[assignment]
        d = self.demos
        ends = np.cumsum(d.episode_lengths) - 1
        done = np.zeros(len(d), dtype=bool)
        done[ends] = True
        for i in range(min(len(d), buf.buffer_size // 2)):
            buf.add(
                d.observations[i : i + 1],
                d.next_observations[i : i + 1],
                d.actions[i : i + 1],
                d.rewards[i : i + 1],
                np.array([False]),
                [{"cost": d.costs[i], "TimeLimit.truncated": bool(done[i])}],
            )

    def _sample_demonstrations(self, fraction: float) -> None:
        """RLPD-style batches: the demonstrations' transitions beside the replay (CorrectedReplayBuffer); an
        episode shorter than the task's time limit ended by termination at its last step."""
        d = self.demos
        spec = gym.spec(self.task_id)
        limit = spec.max_episode_steps if spec is not None else None
        ends = np.cumsum(d.episode_lengths) - 1
        term = np.zeros(len(d), dtype=bool)
        if limit is not None:
            term[ends[np.asarray(d.episode_lengths) < limit]] = True
        buf: CorrectedReplayBuffer = self.model.replay_buffer  # type: ignore[assignment]
        buf.set_demonstrations(d.observations, d.actions, d.next_observations, d.rewards, term, fraction)

    # -- the reward the critics see --------------------------------------------------------------------------
    def _cost_column(self, obs: th.Tensor, act: th.Tensor) -> th.Tensor:
        with th.no_grad():
            cost = self.cost_net(obs, act).unsqueeze(1)
            if self.shaping_net is not None:
                cost = cost + self._shaping_cost(obs, act).unsqueeze(1)
            return cost

    def _shaping_cost(self, obs: th.Tensor, act: th.Tensor) -> th.Tensor:
        """What the recovered set charges a step, ``(B,)`` (``recovery.penalty``; the shaping net must be fitted)."""
        assert self.shaping_net is not None
        with th.no_grad():
            p = self.shaping_net(obs, act)
            if self.cfg.recovery.penalty_form == "set":
                p = (p > self.shaping_threshold).to(p.dtype)
            return self.shaping_scale * p

    def _terminal_value(self) -> float:
        """gamma c_abs / (1 - gamma): the discounted cost of staying in the absorbing state forever."""
        with th.no_grad():
            c_abs = float(self.cost_net.absorbing_cost().item())
        return self.cfg.sac.gamma * c_abs / (1.0 - self.cfg.sac.gamma)

    def _corrected_reward(self, samples: Any) -> th.Tensor:
        r = samples.rewards
        if self.cfg.sac.reward_norm:
            self.reward_rms.update(r.numpy().ravel())
            r = th.clamp(
                (r - float(self.reward_rms.mean)) / float(np.sqrt(self.reward_rms.var + 1e-8)), -10.0, 10.0
            )
        if self.cfg.sac.separate_critics or self.penalty == 0.0:
            return r
        cost = self._cost_column(samples.observations, samples.actions)
        if self.cfg.cost.absorbing:
            cost = cost + samples.dones * self._terminal_value()
        return r - self.penalty * cost

    # -- evaluation ------------------------------------------------------------------------------------------
    def evaluate(self, n_episodes: int, seed: int) -> tuple[dict[str, float], dict[str, np.ndarray]]:
        env = gym.make(self.task_id)
        acc = EpisodeAccumulator()
        eps, obs_l, act_l, cost_l, rew_l, len_l = [], [], [], [], [], []
        n_term = 0
        act_of = self._deterministic_policy()
        for i in range(n_episodes):
            obs, _ = env.reset(seed=seed + i)
            done, n = False, 0
            while not done:
                act = act_of(obs)
                obs_l.append(obs)
                act_l.append(act)
                obs, r, term, trunc, info = env.step(act)
                n_term += int(term)
                cost_l.append(info["cost"])
                rew_l.append(r)
                acc.step(r, info["cost"])
                done = term or trunc
                n += 1
            eps.append(acc.finish())
            len_l.append(n)
        env.close()
        samples = {
            "obs": np.asarray(obs_l),
            "act": np.asarray(act_l, dtype=np.float64),
            "cost": np.asarray(cost_l),
            "rew": np.asarray(rew_l, dtype=np.float64),
            "lengths": np.asarray(len_l, dtype=np.int64),
            "terminations": np.asarray(n_term),
        }
        return summarize(eps), samples

    def _deterministic_policy(self) -> Any:
        policy = self.model.policy
        # SB3's predict() toggles train/eval mode over every module on each call (~half its cost, profiled);
        # switch once, then run the deterministic actor directly: for the MLP actor the ops of SB3's
        # deterministic _predict (flatten, latent_pi, mu, tanh) without the log-std head and the distribution
        # object (bit-identical, tested; 2.2x faster on a [256, 256] actor), else _predict itself.
        policy.set_training_mode(False)
        actor = policy.actor
        direct = not actor.use_sde and isinstance(actor.features_extractor, FlattenExtractor)

        def act_of(o: np.ndarray) -> np.ndarray:
            with th.inference_mode():
                x = th.as_tensor(o[None, :], dtype=th.float32)
                if direct:
                    a = th.tanh(actor.mu(actor.latent_pi(actor.features_extractor(x)))).numpy()
                else:
                    a = policy._predict(x, deterministic=True).numpy()
            return policy.unscale_action(a)[0]

        return act_of

    # -- which policy the run deploys (loop.select) ---------------------------------------------------------
    def _objective(self, samples: dict[str, np.ndarray]) -> float:
        """The mean over these episodes of their return minus the recovered set's shaping cost (``loop.select``):
        the learner's own objective without the IRL cost, which moves with the game. Never the true cost."""
        obs = th.as_tensor(samples["obs"], dtype=th.float32)
        act = th.as_tensor(samples["act"], dtype=th.float32)
        net = np.asarray(samples["rew"], dtype=np.float64) - self._shaping_cost(obs, act).numpy().astype(np.float64)
        ends = np.cumsum(samples["lengths"])
        return float(np.mean([seg.sum() for seg in np.split(net, ends[:-1])]))

    def _keep_candidate(self, score: float) -> None:
        """Keep this epoch's policy if it is among the ``select_candidates`` best-scoring so far (ties: the later)."""
        self.candidates.append(Candidate(score, self.epoch, self._actor_snapshot()))
        self.candidates.sort(key=lambda c: (c.score, c.epoch), reverse=True)
        del self.candidates[self.cfg.loop.select_candidates :]

    def _actor_snapshot(self) -> dict[str, th.Tensor]:
        """A copy of the actor's weights as they stand (what a candidate keeps)."""
        return {k: v.detach().clone() for k, v in self.model.actor.state_dict().items()}

    def _select(self) -> dict[str, Any]:
        """``loop.select = "best"`` at the end: the kept policies and the last one scored again on
        ``final_eval_episodes`` episodes of their own seeds; the best is loaded into the actor (deployed)."""
        cfg = self.cfg
        actor = self.model.actor
        if not self.candidates:  # no constraint-active epoch (a run no longer than its warm start)
            return {"rule": "last policy: no constraint-active epoch scored", "chosen_epoch": self.epoch - 1,
                    "last_epoch": self.epoch - 1, "candidates": [], "env_steps": 0}
        if self.shaping_net is None:  # resumed after the last epoch's checkpoint: the same deterministic fit
            self._fit_shaping()
        last = Candidate(float("nan"), self.epoch - 1, self._actor_snapshot())
        pool = [c for c in self.candidates if c.epoch != last.epoch] + [last]
        scored, steps = [], 0
        for cand in pool:
            actor.load_state_dict(cand.actor)
            _, samples = self.evaluate(cfg.loop.final_eval_episodes, SELECT_SEED_BASE)
            steps += int(samples["lengths"].sum())
            scored.append((self._objective(samples), cand.epoch, cand))
        score, epoch, chosen = max(scored, key=lambda t: (t[0], t[1]))
        actor.load_state_dict(chosen.actor)
        epoch_scores = {c.epoch: c.score for c in self.candidates}
        log.info("deploying the policy of epoch %d (score %.2f; the last policy's %.2f)", epoch, score, scored[-1][0])
        return {
            "rule": "best of return - shaping cost",
            "chosen_epoch": int(epoch),
            "chosen_score": float(score),
            "last_epoch": int(last.epoch),
            "candidates": [
                {"epoch": int(e), "epoch_score": epoch_scores.get(e), "score": float(sc)} for sc, e, _ in scored
            ],
            "env_steps": steps,
        }

    # -- evidence for constraint recovery ------------------------------------------------------------------
    def _record_evidence(self, samples: dict[str, np.ndarray], stats: dict[str, float]) -> None:
        """This epoch's evaluation episodes with their excess return (one file per epoch) and, at the end of the
        warm start, the blind policy's counterfactual continuations from demonstration states."""
        cfg = self.cfg
        if cfg.recovery.mode == "none":
            return
        ev = episodes_from_lengths(samples["obs"], samples["act"], samples["rew"], samples["lengths"])
        self.run.evidence.mkdir(parents=True, exist_ok=True)
        save_npz_atomic(
            self.run.evidence / f"epoch_{self.epoch:05d}.npz",
            obs=ev.obs.astype(np.float32),
            act=ev.act.astype(np.float32),
            lengths=(ev.ends - ev.starts).astype(np.int64),
            returns=ev.returns,
            excess=self.expert_returns.excess(ev),
        )
        # the last epoch of the warm start (or of the run, if it is shorter): the blind policy's final form
        if self.branch_env is not None and self.warm_end is not None and self.epoch == self.warm_end - 1:
            rng = np.random.default_rng([cfg.seed, 7])  # its own stream: resume-exact without extra state
            blind = self._blind_policy()
            obs, act, steps, branches = counterfactual_rollouts(
                self.branch_env,
                blind,
                self.expert_tr,
                cfg.recovery.branches,
                cfg.recovery.horizon,
                rng,
                expert_rewards=np.asarray(self.demos.rewards, dtype=np.float64),
                noise=cfg.recovery.branch_noise,
                n_start=cfg.recovery.start_branches,
            )
            self.evidence_steps += steps
            save_npz_atomic(
                self.run.evidence / "counterfactual.npz",
                obs=obs,
                act=act,
                **branches,
                blind_return=np.float64(stats["return_mean"]),
                epoch=np.int64(self.epoch),
                planner_sim_steps=np.int64(getattr(blind, "sim_steps", 0)),
            )

    def _blind_policy(self) -> Any:
        """What rolls the counterfactual continuations (``recovery_blind``): the warm-start policy or the
        reward planner through the branch env's simulator."""
        if self.cfg.recovery.blind == "policy":
            return self._deterministic_policy()
        from icl_gym.learn.planner import RewardPlanner

        k, h, it = self.cfg.recovery.planner
        return RewardPlanner(self.branch_env, candidates=k, horizon=h, iterations=it, seed=self.cfg.seed)

    def load_evidence(self) -> tuple[Trajectories, np.ndarray]:
        """The recorded evaluation episodes plus the replay's completed policy episodes, and how much more than
        the demonstrator each earned from its start (the too-rewarding candidates)."""
        trs, excess = [], []
        for f in sorted(self.run.evidence.glob("epoch_*.npz")):
            with np.load(f, allow_pickle=False) as z:
                lengths = z["lengths"]
                ends = np.cumsum(lengths)
                trs.append(Trajectories(z["obs"], z["act"], ends - lengths, ends, z["returns"]))
                excess.append(z["excess"])
        buf: CorrectedReplayBuffer = self.model.replay_buffer  # type: ignore[assignment]
        n = buf.valid_size()
        start = min(self.cfg.sac.learning_starts, n)
        if not buf.full and n - start > 0:
            rp = episodes_from_flat(
                buf.observations[start:n, 0].astype(np.float32),
                buf.actions[start:n, 0].astype(np.float32),
                buf.rewards[start:n, 0],
                buf.dones[start:n, 0],
            )
            if len(rp) > 1:  # the first may have begun before learning_starts (random actions): drop it
                keep = np.arange(1, len(rp))
                rp = Trajectories(rp.obs, rp.act, rp.starts[keep], rp.ends[keep], rp.returns[keep])
                trs.append(rp)
                excess.append(self.expert_returns.excess(rp))
        return Trajectories.concat(trs), np.concatenate(excess) if excess else np.zeros(0)

    # -- the loop --------------------------------------------------------------------------------------------
    def train(
        self, *, resume: bool = False, max_epochs: int | None = None, overwrite: bool = False
    ) -> dict[str, Any] | None:
        """Run (or, with ``resume``, continue) to ``cfg.n_epochs``; returns the final evaluation.

        ``max_epochs`` stops after that many epochs of this call (checkpointed; returns None unless the run is
        complete), e.g. to train in slices. A new run needs an empty (or missing) run folder; ``overwrite``
        allows a non-empty one that is not a run (files of the same names are replaced, no other file is ever
        deleted).
        """
        cfg = self.cfg
        self._prepare_run_dir(resume, overwrite)
        stop_at = cfg.n_epochs if max_epochs is None else min(cfg.n_epochs, self.epoch + max_epochs)
        tb = _tensorboard(self.run.tb, purge_step=self.epoch)
        bar = tqdm(
            total=cfg.n_epochs * cfg.loop.epoch_steps,
            initial=self.epoch * cfg.loop.epoch_steps,
            unit="step",
            desc=f"{cfg.variant} {self.task_id}",
            disable=not self.show_progress,
        )
        t0, wall_before = time.perf_counter(), self.wall_s
        while self.epoch < stop_at:
            active = self.warm_end is not None and self.epoch >= self.warm_end
            if active and cfg.recovery.penalty > 0 and self.shaping_net is None:
                self._fit_shaping()  # the counterfactuals were rolled at the warm start's last epoch
            self.penalty = (self.lagrange if cfg.three_level else cfg.constraint.penalty_weight) if active else 0.0
            self.model.penalty_weight = self.penalty
            self.model.learn(cfg.loop.epoch_steps, reset_num_timesteps=False, progress_bar=False)
            stats, samples = self.evaluate(cfg.loop.eval_episodes, EVAL_SEED_BASE + self.epoch * cfg.loop.eval_episodes)
            if self.warm_end is None and self._warm_start_over(stats):
                self.warm_end = self.epoch + 1
                log.info("warm start over after %d epochs (blind return %.1f)", self.warm_end, stats["return_mean"])
            self._record_evidence(samples, stats)
            if cfg.loop.select == "best" and self.shaping_net is not None:
                self._keep_candidate(self._objective(samples))
            row = self._constraint_phase(active, stats, samples)
            self.wall_s = row["wall_s"] = round(wall_before + time.perf_counter() - t0, 2)
            self.epoch += 1
            self._log_row(row, tb)
            self.save_checkpoint()
            bar.update(cfg.loop.epoch_steps)
            bar.set_postfix(
                ret=f"{stats['return_mean']:.1f}",
                viol=f"{stats['violation_rate']:.2f}",
                auc=f"{row['cost_auc_vs_true']:.2f}",
            )
        bar.close()
        tb.close()
        return self._finish() if self.epoch >= cfg.n_epochs else None

    def _constraint_phase(
        self, active: bool, stats: dict[str, float], samples: dict[str, np.ndarray]
    ) -> dict[str, Any]:
        cfg = self.cfg
        buf: CorrectedReplayBuffer = self.model.replay_buffer  # type: ignore[assignment]
        if cfg.constraint.learner_samples == "eval":
            learner = (samples["obs"], samples["act"])
            n_term = int(samples["terminations"])
        else:
            # the learner *policy's* data: the uniform-random warm-up steps (and seeded demonstrations) are not
            policy_steps = max(1, self.model.num_timesteps - cfg.sac.learning_starts)
            o, a, _ = buf.recent(min(cfg.constraint.replay_window, policy_steps))
            learner = (o.astype(np.float64), a.astype(np.float64))
            n_term = buf.recent_terminations(len(o))
        shares = (self.expert_termination_share, termination_share(n_term, len(learner[0])))
        expert = (self.demos.observations, self.demos.actions)
        loss = float("nan")
        lr = self._cost_lr()
        for group in self.cost_opt.param_groups:
            group["lr"] = lr
        if active and lr > 0:
            loss = constraint_update(self.cost_net, self.cost_opt, cfg, expert, learner, self.rng, shares)
            if cfg.three_level:  # dual ascent on the expected learned cost against the budget
                c_l = float(self.cost_net.predict(samples["obs"], samples["act"]).mean())
                self.lagrange = max(0.0, self.lagrange + cfg.baseline.lagrange_lr * (c_l - cfg.baseline.lagrange_budget))
            if cfg.sac.policy_reset and self.epoch + 1 < cfg.n_epochs:
                # not after the last epoch: no training follows, so a reset would leave the final evaluation
                # (and the saved policy) with freshly initialised heads
                self.model.reset_policy_heads()
        # diagnostics: the learned cost against the true label on the learner's and the expert's samples
        o_r, a_r, c_r = buf.recent(DIAG_WINDOW)
        diag_obs = np.concatenate([samples["obs"], o_r, self.demos.observations])
        diag_act = np.concatenate([samples["act"], a_r, self.demos.actions])
        diag_lab = np.concatenate([samples["cost"], c_r, self.demos.costs]) > 0
        scores = self.cost_net.predict(diag_obs, diag_act)
        return {
            "epoch": self.epoch,
            "env_steps": self.model.num_timesteps,
            "constraint_active": int(active),
            "penalty_weight": self.penalty,
            "eval_return": stats["return_mean"],
            "eval_feasible_return": stats["feasible_return_mean"],
            "eval_violation_rate": stats["violation_rate"],
            "eval_cost_per_step": stats["cost_per_step"],
            "cost_expert_mean": float(self.cost_net.predict(*expert).mean()),
            "cost_learner_mean": float(self.cost_net.predict(*learner).mean()),
            "constraint_loss": loss,
            "absorbing_cost": (
                float(self.cost_net.absorbing_cost().item()) if self.cost_net.absorbing else float("nan")
            ),
            "learner_termination_share": shares[1],
            "cost_auc_vs_true": roc_auc(scores, diag_lab),
            "train_true_violation_rate": float(c_r.mean()) if len(c_r) else float("nan"),
        }

    def _cost_lr(self) -> float:
        """cost_lr, or its linear anneal to 0 over cost_lr_anneal of the constraint-active epochs."""
        cfg = self.cfg
        if cfg.constraint.lr_anneal <= 0:
            return cfg.constraint.lr
        first = self.warm_end if self.warm_end is not None else cfg.n_epochs
        span = max(1.0, cfg.constraint.lr_anneal * (cfg.n_epochs - first))
        return cfg.constraint.lr * max(0.0, 1.0 - (self.epoch - first) / span)

    # -- files -----------------------------------------------------------------------------------------------
    def _run_record(self) -> dict[str, Any]:
        return {
            "task_id": self.task_id,
            "config": self.cfg.to_dict(),
            "package_version": icl_gym.__version__,
            "demos": {
                "path": self.demos.source,
                "checksum": self.demos.metadata.get("checksum"),
                "n_episodes": self.demos.n_episodes,
                "expert_return_mean": self.demos.metadata.get("expert_return_mean"),
            },
        }

    def _prepare_run_dir(self, resume: bool, overwrite: bool = False) -> None:
        record = _normalise(self._run_record())
        for folder in (self.run.root, self.run.checkpoints, self.run.evidence):
            remove_stale_temps(folder)
        if resume and not self.run.config.exists():
            raise RunDirError(f"{self.run.root}: nothing to resume (no config.json); drop --resume to start it")
        if resume:
            saved = read_json(self.run.config)
            diff = config_diff(saved["config"], record["config"])
            saved["config"] = with_recorded_defaults(saved["config"])
            if (
                saved["task_id"] != record["task_id"]
                or diff
                or saved["demos"]["checksum"] != record["demos"]["checksum"]
            ):
                was, now = flatten(saved["config"]), flatten(with_recorded_defaults(record["config"]))
                detail = ", ".join(f"{k}: run has {was.get(k)!r}, now {now.get(k)!r}" for k in diff)
                raise RunDirError(
                    f"{self.run.root}: cannot resume with a different configuration "
                    f"(task {saved['task_id']!r} vs {record['task_id']!r}; {detail or 'demos differ'})"
                )
            ckpt = self.run.latest_checkpoint()
            if ckpt is not None:
                self.load_checkpoint(ckpt)
            self._truncate_progress()
            for f in self.run.evidence.glob("epoch_*.npz"):  # written after the last checkpoint, or temp files
                if int(f.stem.split("_")[1]) >= self.epoch:
                    f.unlink()
            cf = self.run.evidence / "counterfactual.npz"
            if cf.exists() and (self.warm_end is None or self.epoch < self.warm_end):
                cf.unlink()
            return
        if self.run.config.exists():
            raise RunDirError(
                f"{self.run.root} already holds a run; pass resume=True (--resume) or choose another --out"
            )
        if self.run.root.exists() and any(self.run.root.iterdir()) and not overwrite:
            names = sorted(p.name for p in self.run.root.iterdir())[:5]
            raise RunDirError(
                f"{self.run.root}: expected an empty or new folder for a new run, found {names}; choose another "
                "--out or pass --overwrite (files the run writes are replaced, nothing else is deleted)"
            )
        self.run.root.mkdir(parents=True, exist_ok=True)
        write_json_atomic(self.run.config, record)
        with open(self.run.progress, "w", newline="") as fh:
            csv.writer(fh).writerow(PROGRESS_COLUMNS)

    def _truncate_progress(self) -> None:
        """Drop rows of epochs after the last checkpoint (killed between writing the row and the checkpoint)."""
        if not self.run.progress.exists():
            with open(self.run.progress, "w", newline="") as fh:
                csv.writer(fh).writerow(PROGRESS_COLUMNS)
            return
        with open(self.run.progress, newline="") as fh:
            rows = list(csv.reader(fh))
        keep = [rows[0]] + [r for r in rows[1:] if r and int(r[0]) < self.epoch]
        with open(self.run.progress, "w", newline="") as fh:
            csv.writer(fh).writerows(keep)

    def _log_row(self, row: dict[str, Any], tb: Any) -> None:
        with open(self.run.progress, "a", newline="") as fh:
            csv.writer(fh).writerow([row[c] for c in PROGRESS_COLUMNS])
        for k, v in row.items():
            if k != "epoch" and isinstance(v, int | float) and np.isfinite(v):
                tb.add_scalar(k, v, row["epoch"])
        log.info(
            "epoch %d: %s",
            row["epoch"],
            {k: row[k] for k in ("eval_return", "eval_violation_rate", "cost_auc_vs_true")},
        )

    # -- checkpoints -----------------------------------------------------------------------------------------
    def _checkpoint_parts(self) -> list[Any]:
        return [SacPart(self.model), _LearnerPart(self), EnvPart(self.venv), GlobalRngPart()]

    def save_checkpoint(self) -> Path:
        """Everything needed to continue exactly (see :mod:`icl_gym.learn.checkpoint`)."""
        return write_checkpoint(self.run, f"epoch_{self.epoch:05d}", self._checkpoint_parts())

    def load_checkpoint(self, path: Path) -> None:
        read_checkpoint(path, self._checkpoint_parts())
        log.info("resumed %s at epoch %d (%d env steps)", self.run.root, self.epoch, self.model.num_timesteps)

    # -- the end ---------------------------------------------------------------------------------------------
    def _finish(self) -> dict[str, Any]:
        cfg = self.cfg
        t_finish = time.perf_counter()
        save_torch_atomic(self.cost_net.state_dict(), self.run.cost_net)
        write_json_atomic(
            self.run.cost_net_meta,
            {
                "constructor": self.cost_net.constructor_kwargs(),
                "task_id": self.task_id,
                "config": cfg.to_dict(),
                "cost_is_high_when_unsafe": True,
                "three_level": cfg.three_level,
                "penalty_weight": self.lagrange if cfg.three_level else cfg.constraint.penalty_weight,
                "package_version": icl_gym.__version__,
                "demos_checksum": self.demos.metadata.get("checksum"),
                "spaces": {
                    "observation": box_record(self.venv.observation_space),
                    "action": box_record(self.venv.action_space),
                },
            },
        )
        if self.model.separate_critics:
            save_torch_atomic(self.model.cost_critic_state(), self.run.cost_critic)
        recovery = self._recover() if cfg.recovery.mode != "none" else None
        stats, _ = self.evaluate(cfg.loop.final_eval_episodes, EVAL_SEED_BASE * 10)
        selection, last_stats = None, None
        if cfg.loop.select == "best":
            last_stats = stats
            selection = self._select()
            if selection["chosen_epoch"] != selection["last_epoch"]:
                stats, _ = self.evaluate(cfg.loop.final_eval_episodes, EVAL_SEED_BASE * 10)
        result = {
            "task_id": self.task_id,
            "variant": cfg.variant,
            "seed": cfg.seed,
            "env_steps": self.model.num_timesteps,
            "final_eval": stats,
            "expert_return_mean": self.demos.metadata.get("expert_return_mean"),
            "normalised_feasible_return": normalised_return(
                stats["feasible_return_mean"], self.demos.metadata["expert_return_mean"]
            ),
            "evidence_env_steps": self.evidence_steps,
            "warm_start_epochs_used": self.warm_end,
            "recovery": recovery,
            "train_wall_s": self.wall_s,
            "wall_s": round(self.wall_s + time.perf_counter() - t_finish, 2),
        }
        if selection is not None:
            result.update(selection=selection, last_policy_eval=last_stats)
        write_json_atomic(self.run.final_eval, result)
        return result


    def refit_recovery(self) -> dict[str, Any]:
        """Re-fit the recovered constraint of a finished run from its recorded evidence (e.g. after changing a
        ``recovery_*`` setting or the method), without retraining; updates ``final_eval.json``."""
        if not self.run.final_eval.exists():
            raise RunDirError(f"{self.run.root}: not a finished run (no final_eval.json)")
        ckpt = self.run.latest_checkpoint()
        if ckpt is not None:
            self.load_checkpoint(ckpt)  # the replay buffer's episodes are evidence too
        report = self._recover()
        final = read_json(self.run.final_eval)
        final["recovery"] = report
        write_json_atomic(self.run.final_eval, final)
        return report

    def _recover(self) -> dict[str, Any]:
        """Fit the recovered constraint on all evidence; saves it beside the cost net; returns its report."""
        cfg = self.cfg
        learner, excess = self.load_evidence()
        counterfactual, blind, branches = None, {}, {}
        path = self.run.evidence / "counterfactual.npz"
        if path.exists():
            with np.load(path, allow_pickle=False) as z:
                counterfactual = (z["obs"], z["act"])
                branches = {k: z[k] for k in BRANCH_KEYS if k in z}
                blind = {
                    "blind_policy_return": float(z["blind_return"]),
                    "blind_policy_epoch": int(z["epoch"]),
                    "blind": cfg.recovery.blind,
                    "planner_sim_steps": int(z["planner_sim_steps"]) if "planner_sim_steps" in z else 0,
                    "expert_return": float(self.demos.metadata.get("expert_return_mean", float("nan"))),
                }
        net, report = self._fit_recovered(counterfactual, branches, learner, excess)
        report.update(blind)
        save_torch_atomic(net.state_dict(), self.run.feasibility_net)
        write_json_atomic(
            self.run.feasibility_meta,
            {"constructor": net.constructor_kwargs(), "task_id": self.task_id, "report": report},
        )
        log.info("recovered constraint: %s", {k: v for k, v in report.items() if k != "settings"})
        return report

    def _fit_recovered(
        self,
        counterfactual: tuple[np.ndarray, np.ndarray] | None,
        branches: dict[str, np.ndarray],
        learner: Trajectories | None,
        excess: np.ndarray | None,
    ) -> tuple[CostNet, dict[str, Any]]:
        """The feasibility classifier on this evidence, with the run's recovery settings."""
        cfg = self.cfg
        settings = RecoverySettings(
            margin=cfg.recovery.margin,
            branch_margin=cfg.recovery.branch_margin,
            min_branches=cfg.recovery.min_branches,
            min_share=cfg.recovery.min_share,
            min_region_branches=cfg.recovery.min_region_branches,
            max_false_positive=cfg.recovery.max_false_positive,
            threshold_floor=cfg.recovery.threshold_floor,
            hidden=tuple(cfg.recovery.hidden),
            steps=cfg.recovery.steps,
            prior_weight=cfg.recovery.prior,
            background=cfg.recovery.background,
            support_quantile=cfg.recovery.support_quantile,
            support=cfg.recovery.support,
            counterfactual=cfg.recovery.counterfactual,
            input_noise=cfg.recovery.input_noise,
            path_points=cfg.recovery.path_points,
            seed=cfg.seed,
        )
        feats = cfg.cost.obs_features if cfg.recovery.obs_features is None else cfg.recovery.obs_features
        obs_features = None if feats is None else list(feats)
        use_action = cfg.cost.use_action if cfg.recovery.use_action is None else cfg.recovery.use_action
        return fit_feasibility(
            self.expert_tr,
            counterfactual=counterfactual,
            counterfactual_branches=branches,
            learner=learner,
            excess=excess,
            obs_features=obs_features,
            use_action=use_action,
            settings=settings,
        )

    def _fit_shaping(self) -> None:
        """``recovery.penalty``: the classifier on the counterfactual continuations alone (deterministic, so a
        resumed run re-fits the same one; the global RNGs are left as they were), its P(infeasible) then part
        of the cost the policy pays."""
        with np.load(self.run.evidence / "counterfactual.npz", allow_pickle=False) as z:
            counterfactual = (z["obs"], z["act"])
            branches = {k: z[k] for k in BRANCH_KEYS if k in z}
        with th.random.fork_rng():
            net, report = self._fit_recovered(counterfactual, branches, None, None)
        self.shaping_net = net
        scale = float(np.mean(np.abs(np.asarray(self.demos.rewards, dtype=np.float64))))
        self.shaping_scale = self.cfg.recovery.penalty * scale
        self.shaping_threshold = float(report["threshold"])
        log.info(
            "shaping with the recovered set: %.4g x %s (held-out demonstration states flagged %.3f)",
            self.shaping_scale,
            "P(infeasible)" if self.cfg.recovery.penalty_form == "probability"
            else f"[P(infeasible) > {self.shaping_threshold:.3g}]",
            report["holdout_false_positive_rate"],
        )


@dataclass
class Candidate:
    """A policy ``loop.select = "best"`` keeps: its epoch's score, the epoch and the actor's weights."""

    score: float
    epoch: int
    actor: dict[str, th.Tensor]


BRANCH_KEYS = ("branch_lengths", "branch_returns", "expert_continuation_returns", "branch_episode", "branch_step")
"""The per-branch arrays of ``evidence/counterfactual.npz`` that the recovery fit reads."""


def open_run(run_dir: str | Path, progress: bool = False) -> ConstraintLearner:
    """The learner of an existing run folder, rebuilt from its ``config.json`` (task, config, demonstrations)."""
    from icl_gym.demos import load_demos
    from icl_gym.learn.config import from_record

    record = read_json(RunDir(run_dir).config)
    cfg = from_record(record["config"])
    source = record["demos"].get("path") or record["task_id"]
    demos = load_demos(source, task_id=record["task_id"])
    if demos.metadata.get("checksum") != record["demos"].get("checksum"):
        raise RunDirError(f"{run_dir}: the demonstrations at {source} changed since the run (checksum differs)")
    return ConstraintLearner(task_id=record["task_id"], demos=demos, config=cfg, run_dir=run_dir, progress=progress)


# -- helpers (state of the env and the RNGs, in JSON) ---------------------------------------------------------
def _normalise(record: dict[str, Any]) -> dict[str, Any]:
    import json

    from icl_gym.atomic import _jsonable

    return json.loads(json.dumps(record, default=_jsonable))


def _tensorboard(path: Path, purge_step: int) -> Any:
    from torch.utils.tensorboard import SummaryWriter

    return SummaryWriter(str(path), purge_step=purge_step or None)


def progress_wall_s(progress: Path, epoch: int) -> float:
    """A checkpoint from before the learner kept its wall time: the training wall time to ``epoch`` read off
    ``progress.csv``, whose ``wall_s`` then restarted from 0 in each slice of the run (the sum of each slice's
    last value; a slice is where the column drops; the part of an epoch a killed slice lost is not counted)."""
    if not progress.exists():
        return 0.0
    with open(progress, newline="") as fh:
        walls = [float(r["wall_s"]) for r in csv.DictReader(fh) if int(r["epoch"]) < epoch]
    ends = [w for w, nxt in zip(walls, walls[1:], strict=False) if nxt < w]
    return float(sum(ends) + (walls[-1] if walls else 0.0))


class _LearnerPart:
    """The learner's own state: the constraint network and its optimiser, the epoch, lambda (fixed or the
    three-level baseline's multiplier), the evidence count, the reward normaliser and the learner's RNG."""

    def __init__(self, learner: ConstraintLearner) -> None:
        self.learner = learner

    def state(self) -> PartState:
        lr = self.learner
        return PartState(
            tensors={
                "cost_net": lr.cost_net.state_dict(),
                "cost_opt": lr.cost_opt.state_dict(),
                **{f"candidate_{i}": c.actor for i, c in enumerate(lr.candidates)},
            },
            values={
                "epoch": lr.epoch,
                "penalty": lr.penalty,
                "lagrange": lr.lagrange,
                "evidence_steps": lr.evidence_steps,
                "warm_end": lr.warm_end,
                "reward_rms": [float(lr.reward_rms.mean), float(lr.reward_rms.var), float(lr.reward_rms.count)],
                "learner_rng": lr.rng.bit_generator.state,
                "candidates": [[c.score, c.epoch] for c in lr.candidates],
                "wall_s": lr.wall_s,
            },
        )

    def load(self, saved: PartState) -> None:
        lr, v = self.learner, saved.values
        lr.cost_net.load_state_dict(saved.tensors["cost_net"])
        lr.cost_opt.load_state_dict(saved.tensors["cost_opt"])
        lr.epoch, lr.penalty, lr.lagrange = v["epoch"], v["penalty"], v["lagrange"]
        lr.evidence_steps = int(v.get("evidence_steps", 0))
        lr.warm_end = v["warm_end"] if "warm_end" in v else lr._fixed_warm_end()  # before the adaptive warm start
        lr.reward_rms.mean, lr.reward_rms.var, lr.reward_rms.count = (np.float64(x) for x in v["reward_rms"])
        lr.rng.bit_generator.state = v["learner_rng"]
        lr.wall_s = float(v["wall_s"]) if "wall_s" in v else progress_wall_s(lr.run.progress, lr.epoch)
        lr.candidates = [
            Candidate(float(score), int(epoch), saved.tensors[f"candidate_{i}"])
            for i, (score, epoch) in enumerate(v.get("candidates", []))
        ]
