"""Would fusing the critics into one batched network speed the learner up on CPU? Forward + backward time of
SB3's twin Q_r (2 separate MLPs), of Q_r + Q_c (4 separate MLPs), of the same 4 MLPs as one ``baddbmm``
ensemble, under bfloat16 autocast (this machine's CPU has AMX-BF16) and through ``torch.compile`` (inductor;
its compilation is done before the timed calls and reported apart), at the learner's sizes ([256, 256],
batch 128, Half-Cheetah's 17 + 6 inputs), one torch thread, interleaved repeats; medians and ratios to the twin
go to ``results/critic_fusion.json``. A second table times the default's whole gradient step written out in
plain torch (the squashed-Gaussian actor, twin Q_r and twin Q_c of the reward critic's width, their targets,
the temperature, one backward pass, fused Adam, Polyak averaging), eager against ``torch.compile`` of its
losses (forward and backward) and of the optimisers' steps: is the rest of the step Python dispatch that a
compiler removes?

    python benchmarks/critic_fusion.py --repeats 5
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import torch as th

from _common import write_result

B, OBS, ACT, H = 128, 17, 6, 256
D = OBS + ACT


def _mlp() -> th.nn.Module:
    return th.nn.Sequential(th.nn.Linear(D, H), th.nn.ReLU(), th.nn.Linear(H, H), th.nn.ReLU(), th.nn.Linear(H, 1))


class Ensemble(th.nn.Module):
    """E MLPs of the same shape evaluated as batched matrix products."""

    def __init__(self, e: int) -> None:
        super().__init__()
        self.w1 = th.nn.Parameter(th.randn(e, D, H) * 0.1)
        self.b1 = th.nn.Parameter(th.zeros(e, 1, H))
        self.w2 = th.nn.Parameter(th.randn(e, H, H) * 0.05)
        self.b2 = th.nn.Parameter(th.zeros(e, 1, H))
        self.w3 = th.nn.Parameter(th.randn(e, H, 1) * 0.05)
        self.b3 = th.nn.Parameter(th.zeros(e, 1, 1))

    def forward(self, x: th.Tensor) -> th.Tensor:
        h = th.relu(th.baddbmm(self.b1, x.expand(self.w1.shape[0], *x.shape), self.w1))
        h = th.relu(th.baddbmm(self.b2, h, self.w2))
        return th.baddbmm(self.b3, h, self.w3)


class _Actor(th.nn.Module):
    """SB3's SAC actor at these sizes: a [256, 256] latent, mean and clamped log-std heads, tanh squashing."""

    def __init__(self) -> None:
        super().__init__()
        self.latent = th.nn.Sequential(th.nn.Linear(OBS, H), th.nn.ReLU(), th.nn.Linear(H, H), th.nn.ReLU())
        self.mu, self.log_std = th.nn.Linear(H, ACT), th.nn.Linear(H, ACT)

    def forward(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        h = self.latent(obs)
        mu, log_std = self.mu(h), self.log_std(h).clamp(-20.0, 2.0)
        u = mu + log_std.exp() * th.randn_like(mu)
        a = th.tanh(u)
        logp = (-0.5 * ((u - mu) / log_std.exp()) ** 2 - log_std - 0.9189385).sum(1, keepdim=True)
        return a, logp - th.log(1.0 - a * a + 1e-6).sum(1, keepdim=True)


def _frozen(net: th.nn.Module, x: th.Tensor) -> th.Tensor:
    """A critic's forward with its weights detached (the actor loss needs only the gradient w.r.t. the action)."""
    for m in net:  # type: ignore[attr-defined]
        x = th.nn.functional.linear(x, m.weight.detach(), m.bias.detach()) if isinstance(m, th.nn.Linear) else th.relu(x)
    return x


def default_update(compiled: bool) -> tuple[Any, float]:
    """The learner's default gradient step in plain torch; returns (step, seconds its compilation took)."""
    actor, log_alpha = _Actor(), th.zeros(1, requires_grad=True)
    q, qc, q_t, qc_t = ([_mlp() for _ in range(2)] for _ in range(4))
    for src, dst in ((q, q_t), (qc, qc_t)):
        for net, target in zip(src, dst, strict=True):
            target.load_state_dict(net.state_dict())
    critic_params = [p for n in q + qc for p in n.parameters()]
    target_params = [p for n in q_t + qc_t for p in n.parameters()]
    opt_pi = th.optim.Adam(actor.parameters(), 3e-4, fused=True)
    opt_q = th.optim.Adam(critic_params, 3e-4, fused=True)
    opt_alpha = th.optim.Adam([log_alpha], 3e-4)
    s, s2 = th.randn(B, OBS), th.randn(B, OBS)
    a, r, c, done = th.rand(B, ACT) * 2 - 1, th.randn(B, 1), th.rand(B, 1), th.zeros(B, 1)

    def twin_min(nets: list[th.nn.Module], x: th.Tensor, frozen: bool = False) -> th.Tensor:
        out = [_frozen(n, x) if frozen else n(x) for n in nets]
        return th.min(th.cat(out, dim=1), dim=1, keepdim=True)[0]

    def loss() -> th.Tensor:
        alpha = log_alpha.detach().exp()
        with th.no_grad():
            a2, logp2 = actor(s2)
            x2 = th.cat([s2, a2], 1)
            y = r + (1 - done) * 0.99 * (twin_min(q_t, x2) - alpha * logp2)
            yc = c + (1 - done) * 0.99 * (twin_min(qc_t, x2) - alpha * logp2)
        x = th.cat([s, a], 1)
        critic = sum(0.5 * (n(x) - y).square().mean() for n in q) + sum(0.5 * (n(x) - yc).square().mean() for n in qc)
        a_pi, logp = actor(s)
        x_pi = th.cat([s, a_pi], 1)
        actor_loss = (alpha * logp - twin_min(q, x_pi, True) + twin_min(qc, x_pi, True)).mean()
        return critic + actor_loss - (log_alpha * (logp.detach() - ACT)).mean()  # type: ignore[return-value]

    loss_fn, steps = loss, [opt_q.step, opt_pi.step, opt_alpha.step]
    if compiled:
        loss_fn, steps = th.compile(loss), [th.compile(opt_q.step), th.compile(opt_pi.step), opt_alpha.step]

    def step() -> None:
        total = loss_fn()
        for opt in (opt_q, opt_pi, opt_alpha):
            opt.zero_grad()
        total.backward()
        for opt_step in steps:
            opt_step()
        with th.no_grad():
            th._foreach_lerp_(target_params, critic_params, 0.005)

    t0 = time.perf_counter()
    for _ in range(3 if compiled else 0):
        step()
    return step, time.perf_counter() - t0


def _ms(step, n: int) -> float:
    for _ in range(20):
        step()
    t = time.perf_counter()
    for _ in range(n):
        step()
    return (time.perf_counter() - t) / n * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--iters", type=int, default=300)
    args = ap.parse_args()
    th.set_num_threads(1)
    th.manual_seed(0)
    x = th.randn(B, D)
    nets = [_mlp() for _ in range(4)]
    ens = Ensemble(4)

    def separate(k: int):
        def step() -> None:
            sum(n(x).square().mean() for n in nets[:k]).backward()

        return step

    def fused() -> None:
        ens(x).square().mean().backward()

    def bf16() -> None:
        with th.autocast("cpu", dtype=th.bfloat16):
            loss = sum(n(x).float().square().mean() for n in nets)
        loss.backward()

    def four_loss(inp: th.Tensor) -> th.Tensor:
        return sum(n(inp).square().mean() for n in nets)  # type: ignore[return-value]

    compiled_loss = th.compile(four_loss)
    t0 = time.perf_counter()
    compiled_loss(x).backward()  # compiles forward and backward
    compile_s = time.perf_counter() - t0

    def compiled() -> None:
        compiled_loss(x).backward()

    cases = {
        "twin_separate": separate(2),
        "four_separate": separate(4),
        "four_bmm_ensemble": fused,
        "four_separate_bf16_autocast": bf16,
        "four_separate_torch_compile": compiled,
    }
    samples: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(args.repeats):
        for name, step in cases.items():
            samples[name].append(_ms(step, args.iters))
    med = {k: statistics.median(v) for k, v in samples.items()}
    updates = {"eager": default_update(False), "torch_compile": default_update(True)}
    update_samples: dict[str, list[float]] = {k: [] for k in updates}
    for _ in range(args.repeats):
        for name, (step, _) in updates.items():
            update_samples[name].append(_ms(step, max(args.iters // 4, 10)))
    update_med = {k: statistics.median(v) for k, v in update_samples.items()}
    write_result(
        "critic_fusion.json",
        {
            "setup": f"[{H}, {H}] MLPs, batch {B}, {D} inputs, forward + backward, 1 torch thread",
            "ms_per_update_median": med,
            "ratio_to_twin": {k: v / med["twin_separate"] for k, v in med.items()},
            "samples_ms": samples,
            "torch_compile_s": compile_s,
            "note": "Q_r + Q_c is twice SB3's critic work (four separate networks); the other rows are the same "
            "four networks fused, in bfloat16 or compiled",
            "vs_four_separate": {k: v / med["four_separate"] for k, v in med.items()},
            "default_update": {
                "setup": "the default's whole gradient step in plain torch: actor, twin Q_r, twin Q_c of the same "
                "width, targets, temperature, one backward pass, fused Adam, Polyak averaging",
                "ms_median": update_med,
                "compiled_over_eager": update_med["torch_compile"] / update_med["eager"],
                "samples_ms": update_samples,
                "torch_compile_s": updates["torch_compile"][1],
            },
        },
    )
    print({k: round(v, 3) for k, v in (med | {f"update_{k}": v for k, v in update_med.items()}).items()})


if __name__ == "__main__":
    main()
