"""Per-task tables of a sweep in the learner benchmark's file layout (one ``results/<sweep>_<task>.json`` per task:
``task``, ``runs`` with ``variant`` (the sweep's variant at its budget, ``name@steps``: readers that key runs by
variant never mix two budgets of one variant), ``sweep_variant``, ``seed``, ``env_steps``, ``final_feasible_return``, ``final_violation_rate``,
the two normalised returns, and the summary's per-task IQMs), so per-task readers of ``results/*.json`` see the
sweep's runs too. Rewritten from the sweep's result files; nothing is rerun.

    python benchmarks/sweep_tables.py results/sweeps/five_task_30k
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from icl_gym.sweep import read_results

from _common import write_result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("sweep_dir")
    args = ap.parse_args()
    folder = Path(args.sweep_dir)
    summary = json.loads((folder / "summary.json").read_text())
    results = read_results(folder)
    for task in summary["spec"]["tasks"]:
        runs = sorted((r for r in results if r["task"] == task), key=lambda r: (r["budget"], r["variant"], r["seed"]))
        if not runs:
            continue
        name = f"{summary['sweep']}_{task.split('/')[-1].removesuffix('-v0').lower()}.json"
        write_result(
            name,
            {
                "task": task,
                "sweep": str(folder),
                "runs": [
                    {
                        "variant": f"{r['variant']}@{r['budget']}",  # one configuration per budget
                        "sweep_variant": r["variant"],
                        "seed": r["seed"],
                        "budget": r["budget"],
                        "env_steps": r["final"]["env_steps"],
                        "final_feasible_return": r["final"]["feasible_return"],
                        "final_violation_rate": r["final"]["violation_rate"],
                        "final_normalised_feasible_return": r["final"]["normalised_feasible_return"],
                        "final_paper_normalised_feasible_return": r["final"]["paper_normalised_feasible_return"],
                        "wall_s": r["wall_s"],
                    }
                    for r in runs
                ],
                "per_task_iqm_ci95": {b: e["per_task"].get(task, {}) for b, e in summary["budgets"].items()},
                "paper": summary["paper"].get(task),
                "note": f"from {folder}/results/*.json (one sweep result file per run); IQM over seeds (rliable)",
            },
        )
        print(name)


if __name__ == "__main__":
    main()
