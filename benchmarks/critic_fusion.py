"""Would fusing the critics into one batched network speed the learner up on CPU? Forward + backward time of
SB3's twin Q_r (2 separate MLPs), of Q_r + Q_c (4 separate MLPs), of the same 4 MLPs as one ``baddbmm``
ensemble, under bfloat16 autocast (this machine's CPU has AMX-BF16) and through ``torch.compile`` (inductor;
its compilation is done before the timed calls and reported apart), at the learner's sizes ([256, 256],
batch 128, Half-Cheetah's 17 + 6 inputs), one torch thread, interleaved repeats; medians and ratios to the twin
go to ``results/critic_fusion.json``.

    python benchmarks/critic_fusion.py --repeats 5
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch as th

from _common import write_result

B, D, H = 128, 23, 256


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
        },
    )
    print({k: round(v, 3) for k, v in med.items()})


if __name__ == "__main__":
    main()
