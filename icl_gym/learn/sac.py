"""The forward learner: stable-baselines3 SAC fed a corrected reward, plus the separate cost critic.

Two small pieces against SB3 (tested against its behaviour in ``tests/test_sac_pin.py``):

* :class:`CorrectedReplayBuffer` relabels every *sampled* batch (``samples._replace(rewards=...)``), so a new
  c applies to the whole buffer at once; it also stores the ground-truth ``info["cost"]`` per transition.
* :class:`ICLSAC` is SB3's ``SAC.train`` with the separate-critics option (Q_r from the true reward, Q_c from
  the learned cost, actor loss ``alpha log pi - min Q_r + lambda min Q_c``) and a separate entropy learning rate.
  With ``cost_fn=None`` it performs exactly SB3's update (the pin test checks parameters bit for bit).

``fast_update=True`` computes the same update with less work (``benchmarks/throughput.py`` measures it): the
float32 matrix products on oneDNN's kernels where they keep float32 accuracy (on this project's AMD CPU MKL's
sgemm, torch's default route, took about twice as long), fused Adam and multi-tensor Polyak averaging instead of
per-parameter loops, the critics' weights held out of the actor loss's backward pass (SB3 computes those
gradients and then discards them: only the gradient w.r.t. the actions is needed), one backward pass for Q_r's
and Q_c's losses, the entropy temperature's gradient in closed form (its loss is linear in log alpha), and no
module walk on the two mode switches per env step (:class:`ModeCachedSACPolicy`). The result equals SB3's update
up to float rounding (tested). ``cost_critic_arch`` lets Q_c be narrower than Q_r: it approximates the
discounted sum of a small network's output, so it need not be as wide as the reward critic.
``critic_layer_norm=True`` puts RLPD's LayerNorm after each hidden layer of every critic (Q_r, Q_c, their
targets). ``precision="bfloat16"`` runs the update's network forward passes (actor, critics, targets) under CPU
autocast to bfloat16 and casts their outputs back, so losses, targets, the learned cost and the parameters stay
float32.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.sac.policies import ContinuousCritic, SACPolicy
from torch.nn import functional as F

from icl_gym.learn.config import PRECISIONS

CostFn = Callable[[th.Tensor, th.Tensor], th.Tensor]  # (obs, act) -> (B, 1) learned cost, no grad


def native_bfloat16() -> bool:
    """Whether this CPU multiplies bfloat16 natively (AVX512-BF16 or AMX); elsewhere oneDNN emulates it, slower
    than float32. False where torch cannot tell."""
    cpu = getattr(th, "cpu", None)
    checks = [getattr(cpu, name, None) for name in ("_is_avx512_bf16_supported", "_is_amx_tile_supported")]
    return any(bool(check()) for check in checks if callable(check))


def add_layer_norm(critic: ContinuousCritic) -> None:
    """RLPD's critic (Ball et al., ICML 2023): a LayerNorm after each hidden layer's ``Linear``, before its
    activation; the output layer as it was. In place, on every twin (``qf<i>`` and ``q_networks``); a LayerNorm
    starts as the identity map's affine part (weight 1, bias 0) and draws no random numbers."""
    for idx, q in enumerate(critic.q_networks):
        assert isinstance(q, th.nn.Sequential)
        layers = list(q)
        rebuilt: list[th.nn.Module] = []
        for pos, layer in enumerate(layers):
            rebuilt.append(layer)
            if isinstance(layer, th.nn.Linear) and pos < len(layers) - 1:
                rebuilt.append(th.nn.LayerNorm(layer.out_features, device=layer.weight.device))
        net = th.nn.Sequential(*rebuilt)
        critic.add_module(f"qf{idx}", net)
        critic.q_networks[idx] = net


_PROBE_SHAPES = ((128, 23, 256), (128, 256, 256), (256, 256, 1), (128, 256, 12))  # the update's products


@functools.cache
def onednn_float32_exact() -> bool:
    """Whether torch may send this CPU's float32 matrix products to oneDNN without losing float32 accuracy.

    ``torch.backends.mkldnn.matmul.fp32_precision = "bf16"`` routes float32 products to oneDNN and allows it a
    bfloat16 down-conversion, which oneDNN takes only where it has kernels for it (e.g. AMX); elsewhere it runs
    its float32 kernels, which on this project's AMD EPYC took 0.5-0.6x the time of MKL's sgemm (torch's default
    route) at the critics' sizes. Probed once, on the update's shapes: every product within 1e-5 of float64 (a
    bfloat16 product is off by about 2e-3). False where the setting or oneDNN is missing.
    """
    matmul = getattr(getattr(th.backends, "mkldnn", None), "matmul", None)
    if matmul is None or not th.backends.mkldnn.is_available():
        return False
    gen = th.Generator().manual_seed(0)
    pairs = [(th.randn(m, k, generator=gen), th.randn(k, n, generator=gen)) for m, k, n in _PROBE_SHAPES]
    try:
        with float32_matmul_on_onednn(True, probe=False):
            products = [a @ b for a, b in pairs]
    except (RuntimeError, ValueError):  # a torch that does not take the setting
        return False
    for (a, b), out in zip(pairs, products, strict=True):
        ref = a.double() @ b.double()
        if float((out.double() - ref).abs().max() / ref.abs().max()) > 1e-5:
            return False
    return True


@contextmanager
def float32_matmul_on_onednn(enabled: bool = True, probe: bool = True) -> Iterator[None]:
    """Within the block, float32 matrix products go to oneDNN (see :func:`onednn_float32_exact`; with ``probe``,
    only where that keeps float32 accuracy); torch's setting as it was afterwards, whatever happens."""
    if not enabled or (probe and not onednn_float32_exact()):
        yield
        return
    matmul = th.backends.mkldnn.matmul
    before = matmul.fp32_precision
    matmul.fp32_precision = "bf16"
    try:
        yield
    finally:
        matmul.fp32_precision = before


class CorrectedReplayBuffer(ReplayBuffer):
    """SB3 replay buffer with ``reward_transform(samples) -> rewards`` applied at sample time."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.true_costs = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        self.reward_transform: Callable[[ReplayBufferSamples], th.Tensor] | None = None
        self.demo_fraction = 0.0
        self._demo: dict[str, np.ndarray] | None = None

    def set_demonstrations(
        self, obs: np.ndarray, act: np.ndarray, next_obs: np.ndarray, rew: np.ndarray, term: np.ndarray, fraction: float
    ) -> None:
        """RLPD's symmetric sampling (Ball et al., ICML 2023): ``fraction`` of every sampled batch comes from these
        transitions (kept apart from the online data, never overwritten, never counted as the learner's own);
        ``term`` marks transitions that ended an episode by termination. The reward transform applies to them
        like to the online rows."""
        if not 0.0 <= fraction < 1.0:
            raise ValueError(f"demo fraction: expected a number in [0, 1), got {fraction}")
        f32 = {"obs": obs, "act": act, "next_obs": next_obs, "rew": rew, "term": term}
        self._demo = {k: np.asarray(v, dtype=np.float32).reshape(len(obs), -1) for k, v in f32.items()}
        self.demo_fraction = float(fraction)

    def add(self, obs, next_obs, action, reward, done, infos) -> None:  # type: ignore[override]
        self.true_costs[self.pos] = np.array([float(info.get("cost", 0.0)) for info in infos])
        super().add(obs, next_obs, action, reward, done, infos)

    def sample(self, batch_size: int, env: Any = None) -> ReplayBufferSamples:
        n_demo = int(round(batch_size * self.demo_fraction)) if self._demo is not None else 0
        samples = super().sample(batch_size - n_demo, env=env)
        if n_demo:
            samples = self._with_demonstrations(samples, n_demo)
        if self.reward_transform is None:
            return samples
        return samples._replace(rewards=self.reward_transform(samples))

    def _with_demonstrations(self, samples: ReplayBufferSamples, n: int) -> ReplayBufferSamples:
        if samples.discounts is not None:
            raise ValueError("demonstration sampling does not combine with n-step returns (discounts)")
        d = self._demo
        assert d is not None
        idx = np.random.randint(0, len(d["obs"]), size=n)  # numpy's global RNG, like SB3's (checkpointed)
        extra = (d["obs"][idx], d["act"][idx], d["next_obs"][idx], d["term"][idx], d["rew"][idx])
        fields = ("observations", "actions", "next_observations", "dones", "rewards")
        return samples._replace(
            **{f: th.cat([getattr(samples, f), self.to_torch(x)]) for f, x in zip(fields, extra, strict=True)}
        )

    def valid_size(self) -> int:
        return self.buffer_size if self.full else self.pos

    def _recent_index(self, n: int) -> np.ndarray:
        """Buffer rows of the ``n`` most recent transitions, oldest first."""
        return np.arange(self.pos - min(n, self.valid_size()), self.pos) % self.buffer_size

    def recent_terminations(self, n: int) -> int:
        """How many of the ``n`` most recent transitions of env 0 ended an episode by termination (not time)."""
        idx = self._recent_index(n)
        return int((self.dones[idx, 0] * (1 - self.timeouts[idx, 0])).sum())

    def recent(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The ``n`` most recent (obs, act, true cost) of env 0, oldest first."""
        idx = self._recent_index(n)
        return self.observations[idx, 0], self.actions[idx, 0], self.true_costs[idx, 0]


class ModeCachedSACPolicy(SACPolicy):
    """SB3's SAC policy whose ``set_training_mode`` is cheap: a no-op when the mode is unchanged, else one flag
    set per module of actor and critic (the modules SB3's recursive ``train(mode)`` walk reaches; the target
    critic stays in eval mode, as in SB3).

    SB3 calls it on every ``predict`` (every env step while collecting) and the update switches back, so the mode
    flips twice per env step; the module list is gathered once, and :meth:`forget_modules` drops it when a
    module is replaced (the shared cost heads).
    """

    _mode: bool | None = None
    _flat: list[th.nn.Module] | None = None

    def set_training_mode(self, mode: bool) -> None:
        if mode is self._mode:
            return
        if self._flat is None:
            self._flat = [self, *self.actor.modules(), *self.critic.modules()]
        for module in self._flat:
            module.__dict__["training"] = mode
        self._mode = mode

    def forget_modules(self) -> None:
        """Gather the module list afresh at the next mode switch (after a module was replaced)."""
        self._flat, self._mode = None, None


class ICLSAC(SAC):
    """SAC with an optional separate cost critic. Set ``cost_fn`` / ``penalty_weight`` from the outside."""

    def __init__(
        self,
        *args: Any,
        separate_critics: bool = False,
        ent_lr: float | None = None,
        cost_critic_entropy: bool = True,
        fast_update: bool = False,
        cost_critic_arch: list[int] | None = None,
        shared_cost_critic: bool = False,
        cost_critics: int = 2,
        policy_delay: int = 1,
        precision: str = "float32",
        critic_layer_norm: bool = False,
        **kwargs: Any,
    ) -> None:
        if shared_cost_critic and (not separate_critics or cost_critic_arch is not None or cost_critics != 2):
            raise ValueError(
                "shared_cost_critic needs separate_critics=True, no cost_critic_arch of its own and cost_critics=2"
            )
        if cost_critics not in (1, 2) or policy_delay < 1:
            raise ValueError(f"cost_critics: expected 1 or 2, policy_delay >= 1; got {cost_critics}, {policy_delay}")
        if precision not in PRECISIONS:
            raise ValueError(f"precision: expected {' or '.join(map(repr, PRECISIONS))}, got {precision!r}")
        if precision == "bfloat16" and not native_bfloat16():
            warnings.warn(
                "sac.precision = 'bfloat16' on a CPU without native bfloat16 (no AVX512-BF16 or AMX): the products "
                "are emulated and the update will be slower than in float32",
                RuntimeWarning,
                stacklevel=2,
            )
        self.precision = precision
        self.critic_layer_norm = critic_layer_norm
        self.cost_critics = cost_critics
        self.policy_delay = policy_delay
        self.shared_cost_critic = shared_cost_critic
        self.fast_update = fast_update
        self.cost_critic_arch = cost_critic_arch
        self.separate_critics = separate_critics
        self.ent_lr = ent_lr
        self.cost_critic_entropy = cost_critic_entropy
        self.cost_fn: CostFn | None = None
        self.terminal_cost: Callable[[], float] | None = None  # added to Q_c's target at terminations
        self.penalty_weight = 0.0
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        if self.fast_update:
            if self.policy_class is SACPolicy:
                self.policy_class = ModeCachedSACPolicy
            opt_kwargs = {**self.policy_kwargs.get("optimizer_kwargs", {}), "fused": True}
            self.policy_kwargs = {**self.policy_kwargs, "optimizer_kwargs": opt_kwargs}
        super()._setup_model()
        if self.ent_lr is not None and self.ent_coef_optimizer is not None:
            self.ent_coef_optimizer = th.optim.Adam([self.log_ent_coef], lr=self.ent_lr)
        if self.critic_layer_norm:
            self._layer_norm_critics()
        if self.shared_cost_critic:
            self._add_cost_heads()
        elif self.separate_critics:
            self.cost_critic = self._make_cost_critic()
            self.cost_critic_target = self._make_cost_critic()
            self.cost_critic_target.load_state_dict(self.cost_critic.state_dict())
            self.cost_critic_target.set_training_mode(False)
            self.cost_critic.optimizer = self.policy.optimizer_class(  # type: ignore[call-arg]
                self.cost_critic.parameters(), lr=self.lr_schedule(1), **self.policy.optimizer_kwargs
            )
        self._critic_params = list(self.critic.parameters())
        self._critic_target_params = list(self.critic_target.parameters())
        own = self.has_cost_critic_net
        self._cost_params = list(self.cost_critic.parameters()) if own else []
        self._cost_target_params = list(self.cost_critic_target.parameters()) if own else []

    @property
    def has_cost_critic_net(self) -> bool:
        """Q_c is a network of its own (``cost_critic``), not a head of the reward critic's twins."""
        return self.separate_critics and not self.shared_cost_critic

    def _layer_norm_critics(self) -> None:
        """``critic_layer_norm``: the reward critic's twins and their target with RLPD's LayerNorms (the cost
        critic gets them where it is made); the optimiser is rebuilt over the new parameters."""
        for critic in (self.critic, self.critic_target):
            add_layer_norm(critic)
        self._critic_modules_changed()

    def _critic_modules_changed(self) -> None:
        """After the reward critic's modules were replaced: its target synced to it, the mode-switch list
        gathered afresh, and its optimiser over the new parameters."""
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.set_training_mode(False)  # as SB3 keeps it (new modules start in training mode)
        if isinstance(self.policy, ModeCachedSACPolicy):
            self.policy.forget_modules()
        self.critic.optimizer = self.policy.optimizer_class(  # type: ignore[call-arg]
            self.critic.parameters(), lr=self.lr_schedule(1), **self.policy.optimizer_kwargs
        )

    def _add_cost_heads(self) -> None:
        """Shared trunk: each twin of the reward critic gets a second output, Q_c, on the same hidden layers
        (its last layer ``Linear(h, 1)`` becomes ``Linear(h, 2)``: column 0 Q_r, column 1 Q_c); the critic work per
        update is then plain SAC's. The optimiser and the target are rebuilt over the new parameters."""
        for critic in (self.critic, self.critic_target):
            for q in critic.q_networks:
                last = q[-1]
                assert isinstance(last, th.nn.Linear) and last.out_features == 1
                head = th.nn.Linear(last.in_features, 2).to(self.device)
                with th.no_grad():  # Q_r's column keeps SB3's initialisation, Q_c's is a fresh draw
                    head.weight[:1].copy_(last.weight)
                    head.bias[:1].copy_(last.bias)
                q[-1] = head
        self._critic_modules_changed()

    def cost_critic_state(self) -> dict[str, th.Tensor]:
        """Q_c's weights as a standalone SB3 ``ContinuousCritic`` (what export loads): with the shared trunk,
        the reward critic's twins with their last layer cut to the Q_c row."""
        if not self.shared_cost_critic:
            return self.cost_critic.state_dict()
        state = {k: v.clone() for k, v in self.critic.state_dict().items()}
        for idx, q in enumerate(self.critic.q_networks):
            for name in ("weight", "bias"):
                key = f"qf{idx}.{len(q) - 1}.{name}"
                state[key] = state[key][1:2].clone()
        return state

    def _make_cost_critic(self) -> ContinuousCritic:
        kwargs = dict(self.policy.critic_kwargs)
        if self.cost_critic_arch is not None:
            kwargs["net_arch"] = list(self.cost_critic_arch)
        kwargs["n_critics"] = self.cost_critics
        kwargs = self.policy._update_features_extractor(kwargs, None)
        critic = ContinuousCritic(**kwargs).to(self.device)
        if self.critic_layer_norm:
            add_layer_norm(critic)
        return critic

    def _polyak(self, params: list[th.Tensor], targets: list[th.Tensor]) -> None:
        if self.fast_update:
            with th.no_grad():
                th._foreach_lerp_(targets, params, self.tau)
        else:
            polyak_update(params, targets, self.tau)

    def _q(self, critic: ContinuousCritic, obs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, ...]:
        """A critic's twins on (s, a); with ``precision = "bfloat16"`` their products under CPU autocast and the
        outputs cast back to float32 (in float32 this is the plain call, no cast)."""
        if self.precision == "float32":
            return critic(obs, actions)
        with th.autocast("cpu", dtype=th.bfloat16):
            out = critic(obs, actions)
        return tuple(q.float() for q in out)

    def _pi(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """a ~ pi(s) and log pi(a|s) as (B, A), (B, 1), in the update's precision (outputs float32)."""
        if self.precision == "float32":
            actions, log_prob = self.actor.action_log_prob(obs)
        else:
            with th.autocast("cpu", dtype=th.bfloat16):
                actions, log_prob = self.actor.action_log_prob(obs)
            actions, log_prob = actions.float(), log_prob.float()
        return actions, log_prob.reshape(-1, 1)

    def _column(self, q: th.Tensor, column: int) -> th.Tensor:
        return q[:, column : column + 1] if self.shared_cost_critic else q

    def _twin_min(self, out: tuple[th.Tensor, ...], column: int) -> th.Tensor:
        """The minimum over the twins of one value column (0: Q_r, or a cost critic's own; 1: the shared Q_c)."""
        return th.min(th.cat([self._column(q, column) for q in out], dim=1), dim=1, keepdim=True)[0]

    def _hold_critic_weights(self, hold: bool) -> None:
        """Fast path: no weight gradients for the critics in the actor loss (SB3 computes and discards them)."""
        if self.fast_update:
            for p in self._critic_params + self._cost_params:
                p.requires_grad_(not hold)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """SB3's ``SAC.train`` step for step (entropy, critic, actor, targets), with Q_c beside Q_r when a cost
        is in play; each part is one method below. On the fast path the float32 products go to oneDNN where that
        keeps float32 accuracy (:func:`float32_matmul_on_onednn`)."""
        with float32_matmul_on_onednn(self.fast_update):
            self._train(gradient_steps, batch_size)

    def _train(self, gradient_steps: int, batch_size: int) -> None:
        self.policy.set_training_mode(True)
        use_qc = self.separate_critics and self.cost_fn is not None and self.penalty_weight > 0
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None and self.ent_lr is None:
            optimizers += [self.ent_coef_optimizer]
        if use_qc and self.has_cost_critic_net:
            optimizers.append(self.cost_critic.optimizer)
        self._update_learning_rate(optimizers)
        logs: dict[str, list[float]] = {k: [] for k in ("ent_coef_loss", "ent_coef", "actor_loss", "critic_loss", "cost_critic_loss")}

        for gradient_step in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            if self.use_sde:
                self.actor.reset_noise()
            # delayed policy updates: the actor's pass over s, the temperature and the actor step only every
            # policy_delay-th update (counted over the run, so a resumed run keeps the phase)
            actor_turn = (self._n_updates + gradient_step) % self.policy_delay == 0
            if actor_turn:
                actions_pi, log_prob = self._policy_samples(data)
                ent_coef = self._entropy_step(log_prob, logs)
            else:
                ent_coef = self._current_ent_coef()
            target_q, target_qc = self._targets(data, ent_coef, use_qc)
            self._critic_step(data, target_q, target_qc, logs)
            if actor_turn:
                self._actor_step(data, actions_pi, log_prob, ent_coef, use_qc, logs)
            if gradient_step % self.target_update_interval == 0:
                self._polyak(self._critic_params, self._critic_target_params)
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
                if use_qc and self.has_cost_critic_net:
                    self._polyak(self._cost_params, self._cost_target_params)

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for key in ("ent_coef", "actor_loss", "critic_loss", "cost_critic_loss", "ent_coef_loss"):
            if logs[key]:
                self.logger.record(f"train/{key}", np.mean(logs[key]))

    def _current_ent_coef(self) -> th.Tensor:
        """alpha as it stands (a step without a temperature update)."""
        if self.ent_coef_optimizer is None or self.log_ent_coef is None:
            return self.ent_coef_tensor
        return th.exp(self.log_ent_coef.detach())

    def _policy_samples(self, data: ReplayBufferSamples) -> tuple[th.Tensor, th.Tensor]:
        """a ~ pi(s) with its log-prob (a' ~ pi(s') is drawn later, in :meth:`_targets`, as SB3 does: one actor
        pass over s and s' together would double the actor's backward pass, whose s' half has zero gradient)."""
        return self._pi(data.observations)

    def _entropy_step(self, log_prob: th.Tensor, logs: dict[str, list[float]]) -> th.Tensor:
        """The entropy coefficient alpha (one Adam step on it when it is learned)."""
        ent_coef = self._current_ent_coef()
        if self.ent_coef_optimizer is None or self.log_ent_coef is None:
            logs["ent_coef"].append(ent_coef.item())
            return ent_coef
        assert isinstance(self.target_entropy, float)
        self.ent_coef_optimizer.zero_grad()
        if self.fast_update:  # the loss is linear in log alpha: its gradient without an autograd pass
            with th.no_grad():
                grad = -(log_prob.detach() + self.target_entropy).mean()
                self.log_ent_coef.grad = grad.expand_as(self.log_ent_coef).clone()
                ent_coef_loss = (self.log_ent_coef * grad).sum()
        else:
            ent_coef_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
            ent_coef_loss.backward()
        logs["ent_coef_loss"].append(ent_coef_loss.item())
        logs["ent_coef"].append(ent_coef.item())
        self.ent_coef_optimizer.step()
        return ent_coef

    @th.no_grad()
    def _targets(
        self, data: ReplayBufferSamples, ent_coef: th.Tensor, use_qc: bool
    ) -> tuple[th.Tensor, th.Tensor | None]:
        """Soft Bellman targets of Q_r (true reward) and, when a cost is in play, of Q_c (learned cost)."""
        discounts = data.discounts if data.discounts is not None else self.gamma
        next_actions, next_log_prob = self._pi(data.next_observations)
        next_all = self._q(self.critic_target, data.next_observations, next_actions)
        next_q = self._twin_min(next_all, 0)
        target_q = data.rewards + (1 - data.dones) * discounts * (next_q - ent_coef * next_log_prob)
        if not use_qc:
            return target_q, None
        assert self.cost_fn is not None
        cost = self.cost_fn(data.observations, data.actions)
        if self.terminal_cost is not None:
            cost = cost + data.dones * self.terminal_cost()
        if self.shared_cost_critic:
            next_qc = self._twin_min(next_all, 1)
        else:
            next_qc = self._twin_min(self._q(self.cost_critic_target, data.next_observations, next_actions), 0)
        if self.cost_critic_entropy:  # as in the paper's code: the entropy bootstrap enters both
            next_qc = next_qc - ent_coef * next_log_prob
        return target_q, cost + (1 - data.dones) * discounts * next_qc

    def _critic_step(
        self, data: ReplayBufferSamples, target_q: th.Tensor, target_qc: th.Tensor | None, logs: dict[str, list[float]]
    ) -> None:
        """One Adam step of Q_r's twins (and Q_c's; on the fast path one backward pass for both losses)."""
        out = self._q(self.critic, data.observations, data.actions)
        critic_loss = 0.5 * sum(F.mse_loss(self._column(q, 0), target_q) for q in out)
        assert isinstance(critic_loss, th.Tensor)
        logs["critic_loss"].append(critic_loss.item())
        self.critic.optimizer.zero_grad()
        if self.shared_cost_critic:  # one network, one backward pass, one step
            if target_qc is not None:
                qc_loss = 0.5 * sum(F.mse_loss(q[:, 1:2], target_qc) for q in out)
                logs["cost_critic_loss"].append(qc_loss.item())
                critic_loss = critic_loss + qc_loss
            critic_loss.backward()
            self.critic.optimizer.step()
            return
        joint = target_qc is not None and self.fast_update  # the two losses touch disjoint parameters
        if not joint:
            critic_loss.backward()
            self.critic.optimizer.step()
        if target_qc is None:
            return
        qc_loss = 0.5 * sum(F.mse_loss(q, target_qc) for q in self._q(self.cost_critic, data.observations, data.actions))
        assert isinstance(qc_loss, th.Tensor)
        logs["cost_critic_loss"].append(qc_loss.item())
        self.cost_critic.optimizer.zero_grad()
        (critic_loss + qc_loss if joint else qc_loss).backward()
        if joint:
            self.critic.optimizer.step()
        self.cost_critic.optimizer.step()

    def _actor_step(
        self,
        data: ReplayBufferSamples,
        actions_pi: th.Tensor,
        log_prob: th.Tensor,
        ent_coef: th.Tensor,
        use_qc: bool,
        logs: dict[str, list[float]],
    ) -> None:
        """One Adam step of the actor on alpha log pi - min Q_r (+ lambda min Q_c)."""
        self._hold_critic_weights(True)
        out = self._q(self.critic, data.observations, actions_pi)
        actor_loss = ent_coef * log_prob - self._twin_min(out, 0)
        if use_qc:
            qc = self._twin_min(out, 1) if self.shared_cost_critic else self._twin_min(
                self._q(self.cost_critic, data.observations, actions_pi), 0
            )
            actor_loss = actor_loss + self.penalty_weight * qc
        actor_loss = actor_loss.mean()
        logs["actor_loss"].append(actor_loss.item())
        self.actor.optimizer.zero_grad()
        actor_loss.backward()
        self.actor.optimizer.step()
        self._hold_critic_weights(False)

    def reset_policy_heads(self) -> None:
        """Policy reset (PR): re-initialise the actor's mean / log-std layers and Q_c's last layers (with the
        shared trunk: the Q_c row of each twin's last layer).

        The reward critic, the targets and the replay buffer are kept; Adam's moments of the reset
        parameters are dropped so the fresh layers start from a clean optimiser state.
        """
        layers = [self.actor.mu, self.actor.log_std]
        if self.has_cost_critic_net:
            layers += [q[-1] for q in self.cost_critic.q_networks]
        for layer in layers:
            layer.reset_parameters()  # type: ignore[operator]
            for p in layer.parameters():
                for opt in (
                    self.actor.optimizer,
                    getattr(self.cost_critic, "optimizer", None) if self.has_cost_critic_net else None,
                ):
                    if opt is not None:
                        opt.state.pop(p, None)
        if self.shared_cost_critic:
            self._reset_shared_cost_rows()
        elif self.separate_critics:
            for q, qt in zip(self.cost_critic.q_networks, self.cost_critic_target.q_networks, strict=True):
                qt[-1].load_state_dict(q[-1].state_dict())

    def _reset_shared_cost_rows(self) -> None:
        """The Q_c row of each twin's last layer drawn afresh (as a new ``Linear`` would be), its Adam moments
        zeroed, and copied to the target; Q_r's row is untouched."""
        opt = self.critic.optimizer
        for q, qt in zip(self.critic.q_networks, self.critic_target.q_networks, strict=True):
            last, fresh = q[-1], th.nn.Linear(q[-1].in_features, 1).to(self.device)
            with th.no_grad():
                for p, p_new, p_target in ((last.weight, fresh.weight, qt[-1].weight), (last.bias, fresh.bias, qt[-1].bias)):
                    p[1:2].copy_(p_new)
                    p_target[1:2].copy_(p_new)
                    for moment in opt.state.get(p, {}).values():
                        if isinstance(moment, th.Tensor) and moment.shape == p.shape:
                            moment[1:2].zero_()
