"""A learned constraint on a wall task against the wall itself: ROC-AUC over demonstration states moved along x.

    python benchmarks/recovery_xspread.py --artifact runs/hc_recovery_s0/constraint.onnx --task ICL/HalfCheetahConstrained-v0

Takes the task's demonstration states, replaces x (obs[0]) with values drawn uniformly within ``--width`` of the
wall (Half-Cheetah: [-6, 0]), and scores the artifact's ``cost`` against the true label
(:func:`icl_gym.recovery_eval.wall_spread_metrics`): a step at the wall scores ~1, a ramp in x scores high too,
a cost that reads other features scores ~0.5. Writes ``results/recovery_xspread_<task>.json``.
"""

from __future__ import annotations

import argparse

from _common import write_result


def main() -> None:
    from icl_gym.recovery_eval import wall_spread_metrics
    from icl_runtime import LearnedConstraint

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--artifact", required=True)
    ap.add_argument("--task", required=True)
    ap.add_argument("--width", type=float, default=3.0)
    ap.add_argument("--n", type=int, default=20_000)
    args = ap.parse_args()
    c = LearnedConstraint.load(args.artifact, expected_task=args.task)
    res = {
        "task": args.task,
        "artifact": args.artifact,
        "constraint_kind": c.metadata.constraint_kind,
        **wall_spread_metrics(c, args.task, width=args.width, n=args.n),
    }
    name = args.task.split("/")[-1].lower().replace("-", "_")
    print(write_result(f"recovery_xspread_{name}.json", res))
    print(res)


if __name__ == "__main__":
    main()
