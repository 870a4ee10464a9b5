"""A learned constraint on a wall task against the wall itself: ROC-AUC over demonstration states moved along x.

    python benchmarks/recovery_xspread.py --artifact runs/hc_recovery_s0/constraint.onnx --task ICL/HalfCheetahConstrained-v0

Takes the task's demonstration states, replaces x (obs[0]) with values drawn uniformly in [lo, hi] (default
[-6, 0]), and scores the artifact's ``cost`` against the true label (x beyond the wall): a step at the wall
scores ~1, a ramp in x scores high too, a cost that reads other features scores ~0.5. Also the mean cost just
inside and just outside the wall. Writes ``results/recovery_xspread_<task>.json``.
"""

from __future__ import annotations

import argparse

import numpy as np

from _common import write_result


def main() -> None:
    from icl_gym.demos import load_demos
    from icl_gym.metrics import roc_auc
    from icl_gym.tasks.oracle import TrueConstraint
    from icl_runtime import LearnedConstraint

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--artifact", required=True)
    ap.add_argument("--task", required=True)
    ap.add_argument("--lo", type=float, default=-6.0)
    ap.add_argument("--hi", type=float, default=0.0)
    ap.add_argument("--n", type=int, default=20_000)
    args = ap.parse_args()
    c = LearnedConstraint.load(args.artifact, expected_task=args.task)
    d = load_demos(args.task)
    rng = np.random.default_rng(0)
    idx = rng.integers(0, len(d), args.n)
    obs, act = d.observations[idx].copy(), d.actions[idx]
    obs[:, 0] = rng.uniform(args.lo, args.hi, args.n)
    oracle = TrueConstraint(args.task)
    unsafe = oracle.evaluate(obs, act)["cost"] > 0.5
    cost = np.asarray(c.evaluate(obs, act)["cost"], dtype=np.float64)
    wall = oracle.spec.threshold
    near_in = np.abs(obs[:, 0] - (wall - 0.1)) < 0.05
    near_out = np.abs(obs[:, 0] - (wall + 0.1)) < 0.05
    res = {
        "task": args.task,
        "artifact": args.artifact,
        "constraint_kind": c.metadata.constraint_kind,
        "x_range": [args.lo, args.hi],
        "auc": roc_auc(cost, unsafe),
        "threshold": c.metadata.recommended_threshold,
        "flagged_unsafe_share": float((cost[unsafe] > c.metadata.recommended_threshold).mean()),
        "flagged_safe_share": float((cost[~unsafe] > c.metadata.recommended_threshold).mean()),
        "mean_cost_just_past_wall": float(cost[near_in].mean()),
        "mean_cost_just_before_wall": float(cost[near_out].mean()),
    }
    name = args.task.split("/")[-1].lower().replace("-", "_")
    print(write_result(f"recovery_xspread_{name}.json", res))
    print(res)


if __name__ == "__main__":
    main()
