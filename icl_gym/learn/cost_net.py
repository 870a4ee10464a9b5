"""The constraint network c(s, a): the one torch surface that training, export and tests share."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

BASE_CLIP = 20.0
SOFTPLUS_INIT_BIAS = -2.0  # softplus(-2) ~ 0.13 with slope 0.12: near 0 at the start, yet gradients flow


def _mlp(in_dim: int, hidden: Sequence[int], batch_norm: bool) -> tuple[nn.Sequential, int]:
    """Linear (+ BatchNorm) + ReLU per hidden size; returns the body and its output width."""
    layers: list[nn.Module] = []
    last = in_dim
    for h in hidden:
        layers.append(nn.Linear(last, h))
        if batch_norm:
            layers.append(nn.BatchNorm1d(h))
        layers.append(nn.ReLU())
        last = h
    return nn.Sequential(*layers), last


def _init_head(out: nn.Linear, head: str) -> None:
    """The output layer's start: zero for ``plus``, softplus's start value for ``softplus``, default otherwise."""
    if head == "plus":
        nn.init.zeros_(out.weight)
        nn.init.zeros_(out.bias)
    elif head == "softplus":
        nn.init.zeros_(out.weight)
        nn.init.constant_(out.bias, SOFTPLUS_INIT_BIAS)
    elif head not in ("base", "feasibility", "sigmoid"):
        raise ValueError(f"head: expected plus, base, softplus, feasibility or sigmoid, got {head!r}")


class CostNet(nn.Module):
    """c(s, a) >= 0 (approximately, for ``plus``), high where the expert does not go.

    ``forward(obs, act)`` takes raw float tensors of shape ``(B, obs_dim)`` and ``(B, act_dim)`` and returns
    ``(B,)``. Feature selection and input standardisation are buffers inside the module, so the exported
    graph reads the raw observation and action.

    Heads: ``plus`` LeakyReLU(0.01) on a zero-initialised last layer (the paper's IRL-Plus);
    ``base`` clip to [0, 20] (IRL-Base); ``softplus`` softplus (> 0, unbounded above); ``feasibility`` the
    three-level baseline's 1 - sigmoid (a cost in (0, 1): not closed under scaling, by design of that method);
    ``sigmoid`` P(infeasible) = sigmoid(logits), the recovered constraint's classifier (icl_gym/learn/recovery.py).
    """

    def __init__(
        self,
        *,
        obs_dim: int,
        act_dim: int,
        obs_features: Sequence[int] | None = None,
        use_action: bool = True,
        hidden: Sequence[int] = (64, 64),
        head: str = "plus",
        batch_norm: bool = False,
        input_mean: np.ndarray | None = None,
        input_std: np.ndarray | None = None,
        absorbing: bool = False,
    ) -> None:
        super().__init__()
        obs_idx = list(range(obs_dim)) if obs_features is None else [int(i) for i in obs_features]
        bad = [i for i in obs_idx if not 0 <= i < obs_dim]
        if bad:
            raise ValueError(f"obs_features: expected indices in [0, {obs_dim}), got {bad}")
        self.obs_dim, self.act_dim, self.head = int(obs_dim), int(act_dim), head
        self.use_action = bool(use_action)
        self.register_buffer("obs_index", torch.tensor(obs_idx, dtype=torch.long))
        in_dim = len(obs_idx) + (act_dim if use_action else 0)
        mean = np.zeros(in_dim) if input_mean is None else np.asarray(input_mean, dtype=np.float64)
        std = (
            np.ones(in_dim)
            if input_std is None
            else np.maximum(np.asarray(input_std, dtype=np.float64), 1e-6)
        )
        if mean.shape != (in_dim,) or std.shape != (in_dim,):
            raise ValueError(f"input_mean/std: expected shape ({in_dim},), got {mean.shape} and {std.shape}")
        self.register_buffer("input_mean", torch.tensor(mean, dtype=torch.float32))
        self.register_buffer("input_std", torch.tensor(std, dtype=torch.float32))
        self.body, last = _mlp(in_dim, hidden, batch_norm)
        self.out = nn.Linear(last, 1)
        _init_head(self.out, head)
        self.absorbing = bool(absorbing)
        if self.absorbing:
            # DAC's absorbing-state indicator input, folded into the first layer: the absorbing state is the
            # input at the demonstrations' mean plus an indicator whose first-layer weights are this vector.
            # Ordinary inputs have indicator 0, so forward() (and the exported graph) is unchanged, while c_abs
            # shares the network and moves as fast as any other output (a lone scalar under Adam moves by
            # ~lr per step: too slow, measured).
            if batch_norm:
                raise ValueError(
                    "absorbing=True does not combine with batch_norm (one absorbing row per batch)"
                )
            if not hidden:
                raise ValueError("absorbing=True needs at least one hidden layer")
            self.absorbing_embed = nn.Parameter(torch.zeros(int(hidden[0])))

    def features(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        x = obs.float().index_select(1, self.obs_index)
        if self.use_action:
            x = torch.cat([x, act.float()], dim=1)
        return (x - self.input_mean) / self.input_std

    def logits(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.logits_of_features(self.features(obs, act))

    def logits_of_features(self, x: torch.Tensor) -> torch.Tensor:
        """The head's input for already selected and standardised features ``x`` (B, in_dim)."""
        return self.out(self.body(x)).squeeze(-1)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self._head(self.logits(obs, act))

    def absorbing_cost(self) -> torch.Tensor:
        """c of the absorbing state a terminated episode enters (shape ``(1,)``); only with ``absorbing``."""
        return self._head(self.absorbing_logits())

    def absorbing_logits(self) -> torch.Tensor:
        if not self.absorbing:
            raise ValueError("this CostNet was built without an absorbing-state cost (absorbing=False)")
        first = self.body[0]
        assert isinstance(first, nn.Linear)
        h = first.bias + self.absorbing_embed  # first layer at normalised input 0, indicator 1
        return self.out(self.body[1:](h[None, :])).reshape(1)

    def _head(self, z: torch.Tensor) -> torch.Tensor:
        if self.head == "plus":
            return F.leaky_relu(z, 0.01)
        if self.head == "base":
            return torch.clamp(z, 0.0, BASE_CLIP)
        if self.head == "softplus":
            return F.softplus(z)
        if self.head == "sigmoid":
            return torch.sigmoid(z)
        return 1.0 - torch.sigmoid(z)  # feasibility: cost = 1 - zeta

    @torch.no_grad()
    def predict(self, obs: np.ndarray, act: np.ndarray) -> np.ndarray:
        """numpy in, numpy out: ``(B, obs_dim), (B, act_dim) -> (B,)`` (eval mode, no gradient)."""
        was_training = self.training
        self.eval()
        out = self(
            torch.as_tensor(np.atleast_2d(obs), dtype=torch.float32),
            torch.as_tensor(np.atleast_2d(act), dtype=torch.float32),
        ).numpy()
        self.train(was_training)
        return out

    def constructor_kwargs(self) -> dict:
        """The keyword arguments that rebuild this network: ``CostNet(**kwargs)`` (stored beside the weights)."""
        return {
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "obs_features": self.obs_index.tolist(),
            "use_action": self.use_action,
            "head": self.head,
            "hidden": [m.out_features for m in self.body if isinstance(m, nn.Linear)],
            "batch_norm": any(isinstance(m, nn.BatchNorm1d) for m in self.body),
            "absorbing": self.absorbing,
        }


Absorbing = tuple[torch.Tensor, float, float]
"""(value at the absorbing state, its share of the expert's samples, its share of the learner's samples)."""


def _mean(x: torch.Tensor, absorbing: Absorbing | None, side: int) -> torch.Tensor:
    """E[x] over a side's samples, the absorbing state (after each termination) counted with its share."""
    if absorbing is None:
        return x.mean()
    value, share = absorbing[0], absorbing[1 + side]
    return (1.0 - share) * x.mean() + share * value.squeeze()


def irl_constraint_loss(
    c_expert: torch.Tensor,
    c_learner: torch.Tensor,
    l2_coef: float,
    l2_learner_coef: float = 0.0,
    absorbing: Absorbing | None = None,
) -> torch.Tensor:
    """``E_expert[c] - E_learner[c] + beta E_expert[c^2] (+ beta_l E_learner[c^2])`` (Hugessen et al.; the
    learner-side L2 is this project's switch): minimising it raises c where the learner goes and lowers it
    where the expert goes. With ``absorbing = (c_abs, p_expert, p_learner)`` the absorbing state a terminated
    episode enters is one more state of both occupancies (Kostrikov et al.'s DAC, ICLR 2019)."""
    sq = None if absorbing is None else (absorbing[0] ** 2, absorbing[1], absorbing[2])
    loss = (
        _mean(c_expert, absorbing, 0) - _mean(c_learner, absorbing, 1) + l2_coef * _mean(c_expert**2, sq, 0)
    )
    if l2_learner_coef:
        loss = loss + l2_learner_coef * _mean(c_learner**2, sq, 1)
    return loss


def feasibility_loss(
    net: CostNet, obs_e, act_e, obs_l, act_l, shares: tuple[float, float] | None = None
) -> torch.Tensor:
    """Three-level (MECL-style, Malik et al. 2021) constraint step: maximise
    ``E_expert[log zeta] - log E_learner[zeta]`` with ``zeta = sigmoid(logits)`` = 1 - cost (``shares``: the
    absorbing state's share of the expert's and the learner's samples, as in :func:`irl_constraint_loss`)."""
    log_zeta_e = F.logsigmoid(net.logits(obs_e, act_e))
    log_zeta_l = F.logsigmoid(net.logits(obs_l, act_l))
    if shares is None:
        return -(log_zeta_e.mean() - (torch.logsumexp(log_zeta_l, 0) - np.log(len(log_zeta_l))))
    z_abs = net.absorbing_logits()
    e = _mean(log_zeta_e, (F.logsigmoid(z_abs), *shares), 0)
    return -(e - torch.log(_mean(log_zeta_l.exp(), (torch.sigmoid(z_abs), *shares), 1)))
