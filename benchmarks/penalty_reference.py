"""The penalty path's reference on the 2-D transfer task: does a fresh SAC on r - 10 [true cost] reach the goal?

    python benchmarks/penalty_reference.py --task ICL/PointNavGoalsUpConstrained-v0 --seed 0 --steps 200000 --every 20000

The transfer protocol's penalty path (``icl_gym.transfer.train_and_evaluate(task, "true", ...)``: SAC [64, 64],
batch 128, learning rate 1e-3, 1000 random steps first) trained in chunks of ``--every`` env steps, evaluated
deterministically on the bare task after each (10 episodes, the protocol's evaluation seeds): the learning curve
of the reference the learned penalty would be measured against. The result file (``results/penalty_reference/
<task>_s<seed>.json``) is rewritten after every chunk, ``finished`` false until the last. A goal-reaching episode
earns 100 or more; stopping at the disc's near side earns about 10.
"""

from __future__ import annotations

import argparse
import logging
import time

import gymnasium as gym
import numpy as np
import torch as th

import icl_gym  # noqa: F401
from icl_gym.metrics import run_episodes, summarize
from icl_gym.transfer import fresh_sac, make_env

from _common import write_result

log = logging.getLogger("penalty_reference")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--task", default="ICL/PointNavGoalsUpConstrained-v0")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--every", type=int, default=20_000)
    args = ap.parse_args()
    if args.steps < 1 or args.every < 1:
        raise SystemExit(f"--steps and --every: expected positive integers, got {args.steps} and {args.every}")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    th.set_num_threads(1)
    th.manual_seed(args.seed)
    np.random.seed(args.seed)
    model = fresh_sac(make_env(args.task, "true", None, seed=args.seed), seed=args.seed)
    name = f"penalty_reference/{args.task.split('/')[-1]}_s{args.seed}.json"
    curve: list[dict] = []
    t0, done = time.perf_counter(), 0
    while done < args.steps:
        chunk = min(args.every, args.steps - done)
        model.learn(chunk, reset_num_timesteps=False)
        done += chunk
        stats = summarize(run_episodes(
            gym.make(args.task), lambda o: model.predict(o, deterministic=True)[0], 10, seed=20_000 + args.seed
        ))
        curve.append({"steps": done, "wall_s": round(time.perf_counter() - t0, 1), **stats})
        log.info("%d steps: feasible return %.1f, violation %.2f", done, stats["feasible_return_mean"],
                 stats["violation_rate"])
        write_result(name, {"task": args.task, "mode": "true", "true_weight": 10.0, "seed": args.seed,
                            "finished": done >= args.steps, "curve": curve})


if __name__ == "__main__":
    main()
