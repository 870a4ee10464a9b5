"""The ``icl-gym`` command. It reads arguments and files at the edge and calls the library; nothing imports it."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any


def _table(rows: list[dict[str, Any]], columns: list[str]) -> str:
    widths = {c: max(len(c), *(len(str(r[c])) for r in rows)) for c in columns}
    lines = ["  ".join(c.ljust(widths[c]) for c in columns), "  ".join("-" * widths[c] for c in columns)]
    lines += ["  ".join(str(r[c]).ljust(widths[c]) for c in columns) for r in rows]
    return "\n".join(lines)


def task_rows(family: str | None = None, rollout_episodes: int = 0, seed: int = 0) -> list[dict[str, Any]]:
    """One row per registered task; with ``rollout_episodes`` > 0, a uniform-random policy's metrics too."""
    import gymnasium as gym
    from tqdm import tqdm

    from icl_gym.metrics import run_episodes, summarize
    from icl_gym.tasks import registered_ids, task_definition

    rows = []
    ids = registered_ids(family)
    for task_id in tqdm(ids, desc="tasks", disable=rollout_episodes == 0, unit="task"):
        d = task_definition(task_id)
        env = gym.make(task_id)
        obs_shape, act_shape = env.observation_space.shape or (0,), env.action_space.shape or (0,)
        row: dict[str, Any] = {
            "id": task_id,
            "family": d.family,
            "obs": obs_shape[0],
            "act": act_shape[0],
            "steps": d.max_episode_steps,
            "constraint": d.constraint.describe(),
        }
        if rollout_episodes:
            space = env.action_space
            space.seed(seed)

            def random_policy(_obs: Any, space: Any = space) -> Any:
                return space.sample()

            stats = summarize(run_episodes(env, random_policy, rollout_episodes, seed=seed))
            row.update(
                random_return=round(stats["return_mean"], 2),
                random_feasible=round(stats["feasible_return_mean"], 2),
                random_violation=round(stats["violation_rate"], 2),
            )
        env.close()
        rows.append(row)
    return rows


def _cmd_tasks(args: argparse.Namespace) -> int:
    rows = task_rows(args.family, args.rollout, args.seed)
    cols = ["id", "family", "obs", "act", "steps", "constraint"]
    if args.rollout:
        cols += ["random_return", "random_feasible", "random_violation"]
    print(_table(rows, cols))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="icl-gym", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("tasks", help="list every registered constrained task")
    p.add_argument("--family", choices=["benchmark", "velocity", "transfer"], default=None)
    p.add_argument(
        "--rollout",
        type=int,
        default=0,
        metavar="N",
        help="also roll a uniform-random policy for N episodes per task",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None, metavar="PATH", help="also write the table as JSON")
    p.set_defaults(func=_cmd_tasks)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
