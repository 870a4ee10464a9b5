"""Constraint recovery on the MuJoCo wall tasks, and the filter on their transfer tasks, per variant and seed.

    python benchmarks/recovery_mujoco.py --task ICL/HalfCheetahConstrained-v0 \
        --variants irl-plus+recovery irl-plus+recovery-full irl-plus three-level --seeds 0 1 2

For every (task, variant, seed): train on the task from its shipped demonstrations with the task's own budget
(``icl_gym/learn/task_configs.toml``; resumable run folders in ``runs/bench_recovery_mujoco/``), export, then
measure

* recovery: ROC-AUC / IoU / false-positive and false-negative rates on the task's fixed probe set
  (``icl_gym/demos/data/probes/``: expert, random and constraint-blind rollouts), and ROC-AUC over the
  demonstrations' states moved across the wall (``wall_spread``: a step or ramp at the wall scores ~1, a cost
  that reads posture or speed ~0.5);
* the filter on every transfer task of the task (the registry's ``transfer.of``): a SAC trained on the transfer
  task's reward alone (constraint-blind; one per task and seed, shared by all variants) deployed bare, behind
  the learned filter and behind the same filter with the true constraint (the oracle), MuJoCo lookahead.

Variants: a learner preset, optionally ``+recovery`` (counterfactual recovery with the task's recovery
settings: the classifier reads the root's horizontal position, continuations also from the start states) or
``+recovery-full`` (the same evidence, the classifier reading what c reads: the full state and the action).
One result file per (task, variant, seed) in ``results/recovery_mujoco/``; a finished one is skipped.
``--summary`` aggregates them into ``results/recovery_mujoco.json``.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from _common import RESULTS, cached_blind_policy, learned_row, write_result

ROOT = Path(__file__).resolve().parent.parent
RUNS = ROOT / "runs" / "bench_recovery_mujoco"
OUT = RESULTS / "recovery_mujoco"
SUFFIXES = {
    "": {},
    "recovery": {"recovery": "counterfactual"},
    "recovery-full": {"recovery": "counterfactual", "recovery_obs_features": None, "recovery_use_action": None},
}


def learner_config(task: str, variant: str, seed: int, steps: int | None) -> Any:
    from icl_gym.learn import make_config

    preset, _, extra = variant.partition("+")
    if extra not in SUFFIXES:
        raise SystemExit(f"unknown variant suffix {extra!r} in {variant!r} (known: {sorted(k for k in SUFFIXES if k)})")
    overrides: dict[str, Any] = {"seed": seed, **SUFFIXES[extra]}
    if steps is not None:
        overrides["total_steps"] = steps
    return make_config(preset, task, overrides=overrides)


def transfer_tasks(task: str) -> list[str]:
    from icl_gym.tasks.registry import load_definitions

    return sorted(d.id for d in load_definitions() if d.transfer_of == task)


def _name(task: str, variant: str, seed: int) -> str:
    return f"{task.split('/')[-1]}.{variant}.s{seed}"


def run_one(task: str, variant: str, seed: int, steps: int | None, blind_steps: int, episodes: int) -> Path:
    from icl_gym.demos import load_demos
    from icl_gym.export import export_constraint
    from icl_gym.learn import ConstraintLearner
    from icl_gym.recovery_eval import filter_transfer, probe_metrics, wall_spread_metrics
    from icl_runtime import LearnedConstraint

    out = OUT / f"{_name(task, variant, seed)}.json"
    if out.exists():
        return out
    run = RUNS / _name(task, variant, seed)
    cfg = learner_config(task, variant, seed, steps)
    t0 = time.perf_counter()
    learner = ConstraintLearner(task_id=task, demos=load_demos(task), config=cfg, run_dir=run)
    learner.train(resume=(run / "config.json").exists())
    train_s = time.perf_counter() - t0
    artifact = export_constraint(run, run / "constraint.onnx")
    c = LearnedConstraint.load(artifact)
    row: dict[str, Any] = {
        **learned_row(task, variant, seed, run, c, train_s),
        "config": cfg.to_dict(),
        "probe": probe_metrics(c, task),
        "wall_spread": wall_spread_metrics(c, task),
        "transfer": {},
    }
    for tr in transfer_tasks(task):
        t1 = time.perf_counter()
        policy = cached_blind_policy(tr, seed, blind_steps, RUNS / "blind")
        row["transfer"][tr] = filter_transfer(tr, policy, c, episodes=episodes, seed=seed, lookahead="mujoco")
        row["transfer"][tr]["wall_s"] = round(time.perf_counter() - t1, 1)
    write_result(str(out.relative_to(RESULTS)), row)
    return out


def summary() -> Path:
    """Per (task, variant): the per-seed figures side by side, in seed order."""
    table: dict[str, dict[str, Any]] = {}
    files = sorted(OUT.glob("*.json"))
    for f in files:
        r = json.loads(f.read_text())
        t = table.setdefault(r["task"], {}).setdefault(r["variant"], {"seeds": []})
        t["seeds"].append(r["seed"])
        probe, spread = r["probe"], r["wall_spread"]
        for key, value in (
            ("normalised_feasible_return", r["normalised_feasible_return"]),
            ("source_violation", r["source_eval"]["violation_rate"]),
            ("probe_auc", probe["all"]["auc"]),
            ("probe_iou", probe["all"]["iou"]),
            ("expert_fpr", probe["expert_false_positive_rate"]),
            ("blind_fnr", probe["blind_violation_false_negative_rate"]),
            ("wall_spread_auc", spread["auc"]),
            ("wall_spread_flagged_unsafe", spread["flagged_unsafe_share"]),
            ("wall_spread_flagged_safe", spread["flagged_safe_share"]),
            ("env_steps", r["env_steps"]),
        ):
            t.setdefault(key, []).append(value)
        for tr, rows in r["transfer"].items():
            cell = t.setdefault("transfer", {}).setdefault(tr, {})
            for name in ("none", "filter", "oracle_filter"):
                for k in ("violation_rate", "feasible_return_mean"):
                    cell.setdefault(name, {}).setdefault(k, []).append(rows[name][k])
            cell.setdefault("filter", {}).setdefault("feasible_return_vs_oracle", []).append(
                rows["filter"]["feasible_return_vs_oracle"]
            )
    for variants in table.values():
        for t in variants.values():
            order = np.argsort(t["seeds"])
            _reorder(t, order)
    return write_result("recovery_mujoco.json", {"tasks": table, "runs": len(files)})


def _reorder(d: dict[str, Any], order: np.ndarray) -> None:
    for k, v in d.items():
        if isinstance(v, dict):
            _reorder(v, order)
        elif isinstance(v, list):
            d[k] = [v[i] for i in order]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--task", default="ICL/HalfCheetahConstrained-v0")
    ap.add_argument("--variants", nargs="+", default=["irl-plus+recovery"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--steps", type=int, default=None, help="default: the task's total_steps")
    ap.add_argument("--blind-steps", type=int, default=30_000)
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--summary", action="store_true", help="only aggregate the finished result files")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    import torch as th

    th.set_num_threads(1)
    if not args.summary:
        for seed in args.seeds:
            for variant in args.variants:
                print(run_one(args.task, variant, seed, args.steps, args.blind_steps, args.episodes), flush=True)
    print(summary())


if __name__ == "__main__":
    main()
