"""Trials of CI's full-loop learning check over many seeds (the issue's bar for a full-loop test in CI).

    python benchmarks/full_loop_trials.py --seeds 0 1 2 3 4 5 6 7 8 9

Runs exactly the configuration of ``tests/test_learn.py::test_full_loop_moves_the_cost_the_right_way``
(icl-stable on the 2-D task, the tests' TINY budget, 1000 env steps) for each seed and records whether every
constraint-active epoch ended with the learned cost higher on the learner's samples than on the expert's.
Writes ``results/full_loop_trials.json``.
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
from pathlib import Path

from icl_gym.demos import load_demos
from icl_gym.learn import ConstraintLearner, make_config

from _common import write_result

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from conftest import TASK, TINY  # noqa: E402  (the test's own budget, not a copy)


def trial(seed: int) -> dict:
    cfg = make_config("icl-stable", TASK, overrides={**TINY, "total_steps": 1000, "seed": seed})
    with tempfile.TemporaryDirectory() as run:
        ConstraintLearner(
            task_id=TASK, demos=load_demos(TASK), config=cfg, run_dir=run, progress=False
        ).train()
        with open(Path(run) / "progress.csv") as fh:
            active = [r for r in csv.DictReader(fh) if r["constraint_active"] == "1"]
    gaps = [float(r["cost_learner_mean"]) - float(r["cost_expert_mean"]) for r in active]
    return {"seed": seed, "passed": bool(active) and min(gaps) > 0, "learner_minus_expert_cost": gaps}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", nargs="+", type=int, default=list(range(10)))
    args = ap.parse_args()
    rows = [trial(s) for s in args.seeds]
    for r in rows:
        print(r)
    write_result(
        "full_loop_trials.json",
        {
            "test": "tests/test_learn.py::test_full_loop_moves_the_cost_the_right_way",
            "seeds": args.seeds,
            "passed": sum(r["passed"] for r in rows),
            "trials": rows,
        },
    )


if __name__ == "__main__":
    main()
