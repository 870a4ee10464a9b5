"""Env steps per second of every task beside its bare Gymnasium v5 base env, interleaved in one run.

    python benchmarks/env_overhead.py --steps 3000 --repeats 5

Writes ``results/env_overhead.json``: per task the median steps/s of both and their ratio (ours / base).
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import icl_gym
from icl_gym.tasks import registered_ids, task_definition

from _common import write_result

gym.register_envs(icl_gym)


def steps_per_second(env: gym.Env, actions: np.ndarray) -> float:
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return len(actions) / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    rows = []
    for task_id in tqdm(registered_ids(), desc="tasks"):
        d = task_definition(task_id)
        if d.base_env not in gym.registry:
            continue  # our own 2-D task has no upstream base env
        ours, base = gym.make(task_id), gym.make(d.base_env, **d.bare_base_kwargs())
        actions = (
            np.random.default_rng(0).uniform(-1, 1, (args.steps, *ours.action_space.shape))
            * ours.action_space.high
        )
        ours_sps, base_sps = [], []
        for _ in range(args.repeats):  # interleaved, so drifts in machine load hit both alike
            ours_sps.append(steps_per_second(ours, actions))
            base_sps.append(steps_per_second(base, actions))
        ratios = [o / b for o, b in zip(ours_sps, base_sps, strict=True)]
        rows.append(
            {
                "task": task_id,
                "base_env": d.base_env,
                "ours_steps_per_s_median": statistics.median(ours_sps),
                "base_steps_per_s_median": statistics.median(base_sps),
                "ratio_median": statistics.median(ratios),
            }
        )
    overall = statistics.median(r["ratio_median"] for r in rows)
    path = write_result(
        "env_overhead.json",
        {"steps": args.steps, "repeats": args.repeats, "median_ratio_over_tasks": overall, "tasks": rows},
    )
    for r in rows:
        print(
            f"{r['task']:42s} ours {r['ours_steps_per_s_median']:8.0f}/s  base {r['base_steps_per_s_median']:8.0f}/s  "
            f"ratio {r['ratio_median']:.3f}"
        )
    print(f"median ratio {overall:.3f} -> {path}")


if __name__ == "__main__":
    main()
