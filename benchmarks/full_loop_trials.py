"""Trials of CI's learning checks over many seeds (the issues' bar: a learning check in CI is reliable over 10 seeds).

    python benchmarks/full_loop_trials.py --seeds 0 1 2 3 4 5 6 7 8 9
    python benchmarks/full_loop_trials.py --check preset --seeds 0 1 2 3 4 5 6 7 8 9
    python benchmarks/full_loop_trials.py --check preset --set sac.shared_cost_critic=true --out preset_check_trials_shared.json

``full-loop`` runs exactly the configuration of ``tests/test_learn.py::test_full_loop_moves_the_cost_the_right_way``
(icl-stable on the 2-D task, the tests' TINY budget, 1000 env steps) for each seed and records whether every
constraint-active epoch ended with the learned cost higher on the learner's samples than on the expert's
(``results/full_loop_trials.json``). ``preset`` runs ``tests/test_learn.py::test_the_recommended_preset_recovers_the_disc``
(the recommended preset ``icl-shaped`` on the 2-D task, ``conftest.PRESET_CHECK``) through the test's own helper
and bar, and records every measured quantity, the policy's final violation rate and return share too
(``results/preset_check_trials.json``). ``--set FIELD=JSON`` (as ``icl-gym train --set``) runs the same check
with a switch changed, the trial of a switch before a preset or the default takes it; ``--out`` names its file.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from icl_gym.cli import parse_set
from icl_gym.demos import load_demos
from icl_gym.learn import ConstraintLearner, make_config

from _common import write_result

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from conftest import (  # noqa: E402  (the tests' own budgets, helpers and bar, not copies)
    PRESET_BAR,
    PRESET_CHECK,
    TASK,
    TINY,
    cost_gaps,
    cost_moved,
    preset_check,
    preset_check_passed,
)


def full_loop_trial(seed: int, overrides: dict) -> dict:
    cfg = make_config("icl-stable", TASK, overrides={**TINY, "total_steps": 1000, **overrides, "seed": seed})
    with tempfile.TemporaryDirectory() as run:
        ConstraintLearner(
            task_id=TASK, demos=load_demos(TASK), config=cfg, run_dir=run, progress=False
        ).train()
        gaps = cost_gaps(run)
    return {"seed": seed, "passed": cost_moved(gaps), "learner_minus_expert_cost": gaps}


def preset_trial(seed: int, overrides: dict) -> dict:
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as run:
        m = preset_check(seed, run, overrides)
    return {**m, "passed": preset_check_passed(m), "wall_s": time.perf_counter() - t0}


CHECKS = {  # --check: (one seed's trial, result file, what the file records beside the trials)
    "full-loop": (
        full_loop_trial,
        "full_loop_trials.json",
        {"test": "tests/test_learn.py::test_full_loop_moves_the_cost_the_right_way"},
    ),
    "preset": (
        preset_trial,
        "preset_check_trials.json",
        {
            "test": "tests/test_learn.py::test_the_recommended_preset_recovers_the_disc",
            "budget": PRESET_CHECK,
            "bar": PRESET_BAR,
        },
    ),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--check", choices=tuple(CHECKS), default="full-loop")
    ap.add_argument("--seeds", nargs="+", type=int, default=list(range(10)))
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=JSON", help="a config override")
    ap.add_argument("--out", default=None, help="result file name (default: the check's own)")
    args = ap.parse_args()
    trial, name, extra = CHECKS[args.check]
    overrides = parse_set(args.set)
    rows = []
    for s in args.seeds:
        rows.append(trial(s, overrides))
        print(rows[-1], flush=True)
    write_result(
        args.out or name,
        {**extra, "overrides": overrides, "seeds": args.seeds, "passed": sum(r["passed"] for r in rows), "trials": rows},
    )


if __name__ == "__main__":
    main()
