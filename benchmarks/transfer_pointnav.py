"""Transfer table on the 2-D task: a fresh SAC on a reward/goal transfer and a dynamics transfer, trained
(a) without a constraint, (b) with the learned penalty, (c) behind the safety filter, (d) with the true
constraint (penalty 10 per violating step), with constraints from IRL (icl-stable, irl-plus) and from the
three-level baseline side by side.

    python benchmarks/transfer_pointnav.py --seeds 0 1 2 --steps 12000 --sources icl-stable three-level

Needs the learner benchmark's runs (``benchmarks/learner.py``: ``runs/bench_pointnav/<variant>_s<seed>/
constraint.onnx``); constraint seed s is applied with SAC seed s. Each result is cached in
``runs/bench_transfer/`` (re-running skips finished cells). Writes ``results/transfer_pointnav.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from icl_gym.stats import iqm_ci
from icl_gym.transfer import train_and_evaluate

from _common import restat, write_result

ROOT = Path(__file__).resolve().parent.parent
CACHE = ROOT / "runs" / "bench_transfer"
TASKS = {
    "ICL/PointNavGoalUpConstrained-v0": "reward (new goal)",
    "ICL/PointNavHeavyConstrained-v0": "dynamics",
}


def cell(task: str, mode: str, source: str | None, seed: int, steps: int) -> dict:
    key = f"{task.split('/')[-1]}__{mode}__{source or 'none'}__s{seed}__{steps}.json"
    path = CACHE / key
    if path.exists():
        return json.loads(path.read_text())
    artifact = None
    if source is not None:
        artifact = ROOT / "runs" / "bench_pointnav" / f"{source}_s{seed}" / "constraint.onnx"
        if not artifact.exists():
            raise FileNotFoundError(f"{artifact}: run benchmarks/learner.py first")
    row = train_and_evaluate(task, mode, artifact, steps=steps, seed=seed)
    row["constraint_source"] = source
    CACHE.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(row))
    return row


def summarize_cells(rows: list[dict], sources: list[str]) -> list[dict]:
    """One row per (task, mode, constraint source): IQM [95 % stratified-bootstrap CI] over seeds (rliable)."""
    table = []
    for task in TASKS:
        for mode, src in [("none", None), ("true", None)] + [(m, s) for s in sources for m in ("penalty", "filter")]:
            mine = [r for r in rows if r["task"] == task and r["mode"] == mode and r["constraint_source"] == src]
            table.append(
                {
                    "task": task,
                    "transfer": TASKS[task],
                    "mode": mode,
                    "constraint_source": src or "-",
                    "seeds": [r["seed"] for r in mine],
                    **{
                        f"{name}_iqm_ci95": iqm_ci({task: [r[k] for r in mine]})
                        for name, k in (
                            ("feasible_return", "feasible_return_mean"),
                            ("violation_rate", "violation_rate"),
                            ("return", "return_mean"),
                        )
                    },
                }
            )
    return table


def _resummarize(payload: dict) -> dict:
    sources = list(dict.fromkeys(r["constraint_source"] for r in payload["runs"] if r["constraint_source"]))
    payload["table"] = summarize_cells(payload["runs"], sources)
    return payload


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--steps", type=int, default=12_000)
    ap.add_argument("--sources", nargs="+", default=["icl-stable", "three-level"])
    ap.add_argument(
        "--shard",
        type=int,
        nargs=2,
        default=[0, 1],
        metavar=("I", "N"),
        help="run only cells i, i+N, ... (two processes on two cores); the last shard to finish writes",
    )
    ap.add_argument(
        "--modes",
        nargs="+",
        default=["none", "true", "penalty", "filter"],
        help="run only these modes now (the table is written once every cell exists)",
    )
    ap.add_argument(
        "--restat", action="store_true", help="only recompute the table of the committed result file"
    )
    args = ap.parse_args()
    if args.restat:
        print(restat("transfer_pointnav.json", _resummarize))
        return
    cells = []
    for task in TASKS:
        for seed in args.seeds:
            cells += [(task, "none", None, seed), (task, "true", None, seed)]
            cells += [(task, m, src, seed) for src in args.sources for m in ("penalty", "filter")]
    i, n = args.shard
    for k, c in enumerate(cells):
        if k % n == i and c[1] in args.modes:
            cell(*c, args.steps)
    if not all(
        (CACHE / f"{t.split('/')[-1]}__{m}__{s or 'none'}__s{sd}__{args.steps}.json").exists()
        for t, m, s, sd in cells
    ):
        return
    rows = [cell(*c, args.steps) for c in cells]
    table = summarize_cells(rows, args.sources)
    write_result(
        "transfer_pointnav.json",
        {
            "steps": args.steps,
            "seeds": args.seeds,
            "table": table,
            "runs": rows,
            "note": "10 deterministic evaluation episodes per run; IQM [95% CI] over seeds",
        },
    )
    for t in table:
        print(
            f"{t['task']:38s} {t['mode']:8s} {t['constraint_source']:12s} feasible {t['feasible_return_iqm_ci95'][0]:7.1f} "
            f"violation {t['violation_rate_iqm_ci95'][0]:.2f}"
        )


if __name__ == "__main__":
    main()
