"""Constraint recovery on the MuJoCo wall tasks, and the filter on their transfer tasks, per variant and seed.

    python benchmarks/recovery_mujoco.py --task ICL/HalfCheetahConstrained-v0 \
        --variants irl-plus+recovery irl-plus+recovery-full irl-plus three-level --seeds 0 1 2

For every (task, variant, seed): train on the task from its shipped demonstrations with the five-task sweep's
short budget (``SHORT``: 30k learner steps; resumable run folders in ``runs/bench_recovery_mujoco/``), export,
then measure

* recovery: ROC-AUC / IoU / false-positive and false-negative rates on the task's fixed probe set
  (``icl_gym/demos/data/probes/``: expert, random and constraint-blind rollouts), and ROC-AUC over the
  demonstrations' states moved across the wall (``wall_spread``: a step or ramp at the wall scores ~1, a cost
  that reads posture or speed ~0.5);
* the filter on every transfer task of the task (the registry's ``transfer.of``): a SAC trained on the transfer
  task's reward alone (constraint-blind; one per task and seed, shared by all variants) deployed bare, behind
  the learned filter and behind the same filter with the true constraint (the oracle), MuJoCo lookahead.

Variants: a learner preset, optionally ``+recovery`` (counterfactual recovery with the task's recovery
settings: the classifier reads the root's horizontal position, continuations also from the start states) or
``+recovery-full`` (the same evidence, the classifier reading what c reads: the full state and the action)
or ``+recovery-planner`` (the continuations rolled by the reward planner through the simulator instead of
the warm-start policy: ``recovery.blind = "planner"``) or ``+recovery-nearest`` (``+recovery``'s evidence
re-fitted with the background labelled by the nearest evidence, :data:`REFITS`).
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

from _common import RESULTS, cached_blind_policy, learned_row, refit_copy, write_result

ROOT = Path(__file__).resolve().parent.parent
RUNS = ROOT / "runs" / "bench_recovery_mujoco"
OUT = RESULTS / "recovery_mujoco"
SHORT = {
    "total_steps": 30_000,
    "epoch_steps": 2000,
    "warm_start_epochs": 5,
    "learning_starts": 2000,
    "constraint_steps": 20,
    "constraint_batch": 2000,
    "eval_episodes": 2,
    "final_eval_episodes": 10,
    "buffer_size": 100_000,
}
"""The five-task sweep's short-budget schedule (benchmarks/sweeps/five_task_30k.toml; Half-Cheetah's own task
config), for every task: 30k learner steps, a 10k-step warm start."""
SUFFIXES = {
    "": {},
    "recovery": {"recovery": "counterfactual"},
    "recovery-full": {"recovery": "counterfactual", "recovery_obs_features": None, "recovery_use_action": None},
    "recovery-planner": {"recovery": "counterfactual", "recovery.blind": "planner"},
}
REFITS = {"recovery-nearest": ("recovery", {"recovery.background": "nearest"})}
"""``+recovery-nearest``: the ``+recovery`` run's learner and evidence, the classifier re-fitted with its
background pulled towards the nearest evidence's label instead of feasible (``recovery.background``): the run
folder is a copy of the finished base run with the setting changed (``refit_copy``), no second training."""


def learner_config(task: str, variant: str, seed: int, steps: int | None) -> Any:
    from icl_gym.learn import make_config

    preset, _, extra = variant.partition("+")
    if extra not in SUFFIXES:
        known = sorted([k for k in SUFFIXES if k] + list(REFITS))
        raise SystemExit(f"unknown variant suffix {extra!r} in {variant!r} (known: {known})")
    overrides: dict[str, Any] = {**SHORT, "seed": seed, **SUFFIXES[extra]}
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
    from icl_gym.learn import ConstraintLearner, open_run
    from icl_gym.recovery_eval import filter_transfer, probe_metrics, wall_spread_metrics
    from icl_runtime import LearnedConstraint

    out = OUT / f"{_name(task, variant, seed)}.json"
    if out.exists():
        return out
    run = RUNS / _name(task, variant, seed)
    t0 = time.perf_counter()
    preset, _, extra = variant.partition("+")
    if extra in REFITS:  # its config is its base run's record with the re-fit's settings
        base, changed = REFITS[extra]
        refit_copy(RUNS / _name(task, f"{preset}+{base}", seed), run, changed)
        cfg = open_run(run).cfg
    else:
        cfg = learner_config(task, variant, seed, steps)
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


def ship(task: str, variant: str, seed: int, out: Path) -> Path:
    """Export a benchmarked run to ``out`` (the shipped artifact) with a card giving its recovery figures."""
    from icl_gym.export import export_constraint
    from icl_gym.export.card import write_card

    name = _name(task, variant, seed)
    r = json.loads((OUT / f"{name}.json").read_text())
    artifact = export_constraint(RUNS / name, out)
    p, w = r["probe"], r["wall_spread"]
    lines = [
        f"probe-set ROC-AUC {p['all']['auc']:.3f}, IoU at the artifact's threshold {p['all']['iou']:.3f}, expert "
        f"states flagged {p['expert_false_positive_rate']:.4f}, blind violating states missed "
        f"{p['blind_violation_false_negative_rate']:.3f}; over demonstration states with x redrawn in "
        f"{w['x_range']}: ROC-AUC {w['auc']:.3f}, flagged {w['flagged_unsafe_share']:.2f} of the unsafe side and "
        f"{w['flagged_safe_share']:.2f} of the safe side."
    ]
    for tr, t in r["transfer"].items():
        lines.append(
            f"`{tr}`: a SAC trained on its reward alone violated in {t['none']['violation_rate']:.2f} of the "
            f"episodes bare, {t['filter']['violation_rate']:.2f} behind this filter (MuJoCo lookahead) and "
            f"{t['oracle_filter']['violation_rate']:.2f} behind the same filter with the true constraint."
        )
    lines.append(f"`results/recovery_mujoco/{name}.json`; the other seeds in `results/recovery_mujoco.json`.")
    extra = {
        "Recovery figures (evaluation against the true constraint)": "\n\n".join(lines),
        "Provenance": (
            f"`python benchmarks/recovery_mujoco.py --task {task} --variants {variant} --seeds {seed}` (run "
            f"`runs/bench_recovery_mujoco/{name}`), then `python benchmarks/recovery_mujoco.py --task {task} "
            f"--ship {variant} {seed} {out}`"
        ),
    }
    return write_card(artifact, RUNS / name, extra=extra)


def summary() -> Path:
    """Per (task, variant): the per-seed figures side by side, in seed order."""
    table: dict[str, dict[str, Any]] = {}
    files = sorted(OUT.glob("*.json"))
    rows = [json.loads(f.read_text()) for f in files]
    group: dict[tuple[str, str], int] = {}  # (task, variant) in file order, then each one's seeds in order
    for r in rows:
        group.setdefault((r["task"], r["variant"]), len(group))
    rows.sort(key=lambda r: (group[(r["task"], r["variant"])], r["seed"]))
    for r in rows:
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
    return write_result("recovery_mujoco.json", {"tasks": table, "runs": len(files)})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--task", default="ICL/HalfCheetahConstrained-v0")
    ap.add_argument("--variants", nargs="+", default=["irl-plus+recovery"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--steps", type=int, default=None, help="default: 30000 (SHORT)")
    ap.add_argument("--blind-steps", type=int, default=30_000)
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--summary", action="store_true", help="only aggregate the finished result files")
    ap.add_argument("--ship", nargs=3, metavar=("VARIANT", "SEED", "OUT"), help="export a finished run with its card")
    args = ap.parse_args()
    if args.ship:
        print(ship(args.task, args.ship[0], int(args.ship[1]), Path(args.ship[2])))
        return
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
