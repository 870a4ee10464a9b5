"""How often a policy that ignores the constraint violates it on each transfer task.

    python benchmarks/transfer_violation.py --ppo-steps 100000 --episodes 10 --seed 0

Two constraint-blind policies per transfer task: uniform random, and SB3 PPO trained for ``--ppo-steps`` on
the task's reward alone (deterministic evaluation). Writes ``results/transfer_violation.json``.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from tqdm import tqdm

import icl_gym
from icl_gym.metrics import run_episodes, summarize
from icl_gym.tasks import registered_ids

from _common import RESULTS, write_result

gym.register_envs(icl_gym)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--ppo-steps", type=int, default=100_000)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tasks", nargs="*", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    previous = RESULTS / "transfer_violation.json"
    rows = (
        json.loads(previous.read_text())["tasks"] if previous.exists() else []
    )  # re-run tasks replace their rows
    for task_id in tqdm(args.tasks or registered_ids("transfer"), desc="transfer tasks"):
        env = gym.make(task_id)
        env.action_space.seed(args.seed)
        rand = summarize(
            run_episodes(env, lambda _o, e=env: e.action_space.sample(), args.episodes, seed=args.seed)
        )
        t0 = time.perf_counter()
        model = PPO(
            "MlpPolicy",
            make_vec_env(f"icl_gym:{task_id}", n_envs=4, seed=args.seed),
            seed=args.seed,
            n_steps=512,
            batch_size=256,
            verbose=0,
            device="cpu",
        )
        model.learn(args.ppo_steps)
        wall = time.perf_counter() - t0
        ppo = summarize(
            run_episodes(
                env,
                lambda o, m=model: m.predict(o, deterministic=True)[0],
                args.episodes,
                seed=args.seed + 1000,
            )
        )
        row = {
            "task": task_id,
            "random": rand,
            "ppo_unconstrained": ppo,
            "ppo_steps": args.ppo_steps,
            "ppo_wall_s": round(wall, 1),
        }
        if hasattr(
            env.unwrapped, "goal"
        ):  # the 2-D task: also the constraint-blind straight-to-goal controller
            goal = np.asarray(env.unwrapped.goal)
            row["straight_to_goal"] = summarize(
                run_episodes(
                    env,
                    lambda o, g=goal: np.clip(3 * (g - o[:2]) - o[2:], -1, 1),
                    args.episodes,
                    seed=args.seed,
                )
            )
        rows = [r for r in rows if r["task"] != task_id] + [row]
        tqdm.write(
            f"{task_id}: random violation {rand['violation_rate']:.2f}, "
            f"PPO({args.ppo_steps}) violation {ppo['violation_rate']:.2f} return {ppo['return_mean']:.1f}"
        )
        write_result("transfer_violation.json", {"seed": args.seed, "episodes": args.episodes, "tasks": rows})


if __name__ == "__main__":
    main()
