"""Training throughput: env steps/s of the full learner beside plain SB3 SAC, same task, same run.

    python benchmarks/throughput.py --tasks ICL/PointNavConstrained-v0 ICL/HalfCheetahConstrained-v0 --steps 3000

All use [256, 256] nets, batch 128, one gradient step per env step (``utd2``: two), one torch thread; the learner runs
IRL-Plus with the constraint active from the first epoch (separate critics, relabelling, constraint steps and
one deterministic evaluation episode per epoch included; the final evaluation is cut to one episode), in
fourteen settings, each a switch of ``LearnerConfig``: ``paper`` (SB3's update loop and a cost critic of its own as wide
as the reward critic, as in the paper's code), ``default`` (the learner's defaults: the same critics with
``sac.fast_update``, the same update with less work, see ``icl_gym/learn/sac.py``), ``default+qc64`` (also a
[64, 64] cost critic, ``sac.cost_critic_net``), ``shared`` (Q_c a second output of the reward critic's
twins, full width: ``sac.shared_cost_critic``), ``delay2+qc1`` (a full-width cost critic of its own, one Q_c
network instead of twins, ``sac.cost_critics = 1``, and TD3's delayed actor and temperature steps,
``sac.policy_delay = 2``; ``qc1`` and ``delay2`` each alone), ``shared+delay2`` and ``default+bf16`` (the
default with the update's forward passes under CPU autocast to bfloat16, ``sac.precision``; plain SAC stays SB3's
float32), bfloat16 with one Q_c network (``qc1+bf16``) or the shared trunk (``shared+bf16``), RLPD's LayerNorm critics
(``default+ln``, ``sac.critic_layer_norm``) and two gradient steps per env step (``utd2``, ``sac.utd``), and
``recommended`` (the recommended preset ``icl-shaped``'s SAC switches: its critics and half of every batch from
the demonstrations). ``--settings`` picks some of them. Interleaved repeats; medians, the ratios to plain SAC and
the matrix work per gradient step (FlopCounterMode) go to ``results/throughput.json`` (``--out`` names another).
Where this CPU's float32 products keep float32 accuracy on oneDNN (the learner's fast path then sends them there,
``icl_gym/learn/sac.py``), plain SB3 SAC is also timed with that route (``sac+onednn``) and the ratios over it are
recorded too: how much of the learner's speed is the route, which any SB3 user could take;
a cProfile of one ``default`` learner run goes beside it (``results/throughput_profile.txt``).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import torch as th
from stable_baselines3 import SAC
from torch.utils.flop_counter import FlopCounterMode

import icl_gym
from icl_gym.demos import DemoDataset, load_demos
from icl_gym.demos.collect import collect_demos
from icl_gym.learn import ConstraintLearner, make_config
from icl_gym.learn.config import VARIANTS
from icl_gym.learn.sac import float32_matmul_on_onednn, onednn_float32_exact

from _common import RESULTS, write_result

gym.register_envs(icl_gym)


def demos_for(task: str) -> DemoDataset:
    try:
        return load_demos(task)
    except Exception:  # no shipped set yet: random rollouts stand in (throughput does not depend on quality)
        env = gym.make(task)
        env.action_space.seed(0)
        return collect_demos(task, lambda _o: env.action_space.sample(), 2, seed=0, keep_violating=True)


def update_flops(model: SAC, batch: int = 128, steps: int = 2) -> float:
    """Floating-point operations per gradient step (torch's FlopCounterMode: the matrix products, forward and
    backward), averaged over ``steps`` steps (a delayed actor steps every second one), on the model as it stands
    after its timed run."""
    with FlopCounterMode(display=False) as counter:
        model.train(gradient_steps=steps, batch_size=batch)
    return counter.get_total_flops() / steps


class OneDNNSAC(SAC):
    """Plain SB3 SAC with its update's float32 products on oneDNN, as the learner's fast path runs them (where
    that keeps float32 accuracy): the reference that says how much of the learner's speed is that route."""

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        with float32_matmul_on_onednn():
            super().train(gradient_steps, batch_size)


def plain_sac(
    task: str, steps: int, warmup: int, count_flops: bool = False, cls: type[SAC] = SAC
) -> tuple[float, float | None]:
    """Env steps/s of plain SB3 SAC after ``warmup`` steps (and, with ``count_flops``, its work per update)."""
    model = cls(
        "MlpPolicy",
        gym.make(task),
        learning_starts=warmup,
        batch_size=128,
        learning_rate=1e-3,
        policy_kwargs={"net_arch": [256, 256]},
        seed=0,
        device="cpu",
        verbose=0,
    )
    model.learn(warmup)
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    sps = steps / (time.perf_counter() - t0)
    return sps, update_flops(model) if count_flops else None


SETTINGS: dict[str, dict] = {
    "paper": {"sac.fast_update": False, "sac.shared_cost_critic": False},
    "default": {},
    "default+qc64": {"sac.cost_critic_net": (64, 64)},
    "shared": {"sac.shared_cost_critic": True},
    "qc1": {"sac.cost_critics": 1},
    "delay2": {"sac.policy_delay": 2},
    "delay2+qc1": {"sac.policy_delay": 2, "sac.cost_critics": 1},
    "shared+delay2": {"sac.shared_cost_critic": True, "sac.policy_delay": 2},
    "default+bf16": {"sac.precision": "bfloat16"},
    "qc1+bf16": {"sac.cost_critics": 1, "sac.precision": "bfloat16"},
    "shared+bf16": {"sac.shared_cost_critic": True, "sac.precision": "bfloat16"},
    "default+ln": {"sac.critic_layer_norm": True},
    "utd2": {"sac.utd": 2},
    # the recommended preset's forward learner: IRL-Plus with icl-shaped's SAC table (its critics, demonstrations
    # in the batch), so the row follows the preset
    "recommended": {f"sac.{k}": v for k, v in VARIANTS["icl-shaped"]["sac"].items()},
}


def learner(
    task: str,
    steps: int,
    warmup: int,
    demos: DemoDataset,
    setting: dict,
    profile: cProfile.Profile | None = None,
    count_flops: bool = False,
) -> tuple[float, float | None]:
    cfg = make_config(
        "irl-plus",
        task,
        overrides={
            **setting,
            "warm_start": False,
            "epoch_steps": warmup,
            "learning_starts": warmup,
            "total_steps": warmup + steps,
            "sac_net": (256, 256),
            "sac_batch": 128,
            "eval_episodes": 1,
            "final_eval_episodes": 1,  # the timed slice should not include a long final evaluation
            "buffer_size": 100_000,
        },
    )
    run = tempfile.mkdtemp()
    try:
        lrn = ConstraintLearner(task_id=task, demos=demos, config=cfg, run_dir=run, progress=False)
        lrn.train(max_epochs=1)  # warm-up epoch: random actions, no updates yet
        lrn = ConstraintLearner(task_id=task, demos=demos, config=cfg, run_dir=run, progress=False)
        t0 = time.perf_counter()
        if profile:
            profile.enable()
        lrn.train(resume=True)
        if profile:
            profile.disable()
        sps = steps / (time.perf_counter() - t0)
        return sps, update_flops(lrn.model) if count_flops else None  # the constraint is active: Q_c's work counts
    finally:
        shutil.rmtree(run, ignore_errors=True)


def ratios(sps: dict[str, list[float]], settings: dict, over: str) -> dict[str, float]:
    """Each setting's median over the repeats of its env steps/s divided by ``over``'s in the same repeat."""
    return {k: statistics.median(o / s for o, s in zip(sps[k], sps[over], strict=True)) for k in settings}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument(
        "--tasks", nargs="+", default=["ICL/PointNavConstrained-v0", "ICL/HalfCheetahConstrained-v0"]
    )
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--warmup", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--settings", nargs="+", choices=list(SETTINGS), default=list(SETTINGS))
    ap.add_argument("--out", default="throughput.json", help="result file name; its profile goes beside it")
    args = ap.parse_args()
    settings = {k: SETTINGS[k] for k in args.settings}
    th.set_num_threads(1)
    rows = []
    for task in args.tasks:
        demos = demos_for(task)
        plain = {"sac": SAC, "sac+onednn": OneDNNSAC} if onednn_float32_exact() else {"sac": SAC}
        sps: dict[str, list[float]] = {**{k: [] for k in plain}, **{k: [] for k in settings}}
        flops: dict[str, float] = {}
        for rep in range(args.repeats):  # interleaved, so drifts in machine load hit every setting alike
            count = rep == 0  # the work per update is counted once, on the first repeat
            measured = {k: plain_sac(task, args.steps, args.warmup, count and k == "sac", cls) for k, cls in plain.items()}
            for name, setting in settings.items():
                measured[name] = learner(task, args.steps, args.warmup, demos, setting, count_flops=count)
            for name, (speed, work) in measured.items():
                sps[name].append(speed)
                if work is not None:
                    flops[name] = work
        rows.append(
            {
                "task": task,
                "steps_per_s": {k: statistics.median(v) for k, v in sps.items()},
                "ratio_over_plain_sac": ratios(sps, settings, "sac"),
                **({"ratio_over_plain_sac_onednn": ratios(sps, settings, "sac+onednn")} if "sac+onednn" in sps else {}),
                "samples": sps,
                "update_flops": flops,
                "flops_over_plain_sac": {k: flops[k] / flops["sac"] for k in settings},
            }
        )
        print(rows[-1])
    prof = cProfile.Profile()
    learner(args.tasks[-1], args.steps, args.warmup, demos_for(args.tasks[-1]), SETTINGS["default"], prof)
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("cumulative").print_stats(35)
    (RESULTS / f"{Path(args.out).stem}_profile.txt").write_text(buf.getvalue())  # report.py's profile_of
    write_result(
        args.out,
        {
            "steps": args.steps,
            "warmup": args.warmup,
            "repeats": args.repeats,
            "tasks": rows,
            "setup": "[256,256] nets, batch 128, 1 grad step / env step, 1 torch thread",
        },
    )


if __name__ == "__main__":
    main()
