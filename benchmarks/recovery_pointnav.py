"""Constraint recovery on the 2-D task, and the deployer's transfer protocol, per learner variant and seed.

    python benchmarks/recovery_pointnav.py --variants icl-stable+recovery irl-plus three-level --seeds 0 1 2 3 4

For every (variant, seed): train on ``ICL/PointNavConstrained-v0`` from the shipped demonstrations (resumable
run folders in ``runs/bench_recovery/``), export, then measure

* recovery: grid ROC-AUC and IoU of ``{cost > the artifact's threshold}`` with the true disc; probe-set AUC,
  false positives on expert states and false negatives on blind violating states;
* the penalty path on the first transfer task (``ICL/PointNavGoalUpConstrained-v0``): a fresh SAC on ``r - w c`` with the artifact's
  recommended weight, beside one on ``r - 10 [true cost]`` (the reference); with ``--penalty-learner planner``
  instead, on every transfer task, the cross-entropy planner through the simulator with each objective
  (:func:`icl_gym.transfer.plan_and_evaluate`: it explores far enough to find the way round, which the fresh
  SAC on the true penalty does not at the budgets measured);
* the filter on every PointNav transfer task (new goals, new dynamics), a backup-policy filter: each candidate
  action once, then full braking (``icl_runtime.plants.brake``) for the rest of a 20-step horizon, predicted
  with the task's exact point-mass model (``lookahead="model"``; the MuJoCo rollout gives the same states,
  ~100x slower): a SAC policy trained on the transfer
  task's reward alone (constraint-blind; one per task and seed, shared by all variants) deployed bare, behind
  the learned filter and behind the same filter with the true constraint (the oracle), 10 episodes each.

A variant name is a learner preset, optionally with ``+recovery`` (counterfactual constraint recovery on,
``+rewarding``: the same with only out-earning, partly perturbed continuations as evidence, ``+starts``: with
a whole-episode continuation from each demonstration's start, ``+planner``: those continuations rolled by the
constraint-blind reward planner instead of the warm-start SAC; ``+density``, ``+starts-density``,
``+planner-density``: re-fitted without the support radius, ``+ownpath``, ``+planner-ownpath``: re-fitted
dropping only the continuation states on the demonstration's own path, ``+paths``, ``+planner-paths``: those on
its own path or within one demonstrator step of any demonstration state, see :data:`REFITS`;
``icl_gym/learn/recovery.py``). One result file per (variant, seed) in ``results/recovery_pointnav/``; a finished one is
skipped. ``--summary`` aggregates them into ``results/recovery_pointnav.json``.

``--source ICL/PointNavScatterConstrained-v0`` trains on the task whose starts spread over the arena (its
demonstrations pass the disc from many directions, hugging it at 0.05 m) and writes ``results/
recovery_pointnav_scatter/`` and ``results/recovery_pointnav_scatter.json``; everything measured after training
(grid, the fixed-start task's probe set, the same transfer tasks, blind policies and penalty references) is the
same, so the two sources' rows compare directly. ``--source ICL/PointNavGoalsConstrained-v0`` trains on the
goal-conditioned task (a start and a goal per episode, the goal observed: demonstrations in every direction)
and measures on its own probe set and on the same three transfer situations with the goal observed
(:data:`GOALS_TRANSFER`), written to ``results/recovery_pointnav_goals/``.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from _common import RESULTS, cached_blind_policy, learned_row, provenance, refit_copy, write_result

log = logging.getLogger("recovery_pointnav")
ROOT = Path(__file__).resolve().parent.parent
RUNS = ROOT / "runs" / "bench_recovery"
SOURCE = "ICL/PointNavConstrained-v0"
GOALS = "ICL/PointNavGoalsConstrained-v0"
SOURCES = {
    SOURCE: "recovery_pointnav",
    "ICL/PointNavScatterConstrained-v0": "recovery_pointnav_scatter",
    GOALS: "recovery_pointnav_goals",
}
"""Source task -> the stem of its result folder and summary file (its runs in ``runs/bench_recovery/<stem>/``,
the fixed-start task's in ``runs/bench_recovery/`` as before)."""
OUT = RESULTS / SOURCES[SOURCE]
TRANSFER = (
    "ICL/PointNavGoalUpConstrained-v0",
    "ICL/PointNavGoalDownConstrained-v0",
    "ICL/PointNavHeavyConstrained-v0",
)
GOALS_TRANSFER = (
    "ICL/PointNavGoalsUpConstrained-v0",
    "ICL/PointNavGoalsDownConstrained-v0",
    "ICL/PointNavGoalsHeavyConstrained-v0",
)
"""The goal-observing source's transfer tasks: the same three situations (start, goals, plant) as
:data:`TRANSFER`, with the goal in the observation (its constraint reads a 6-dim observation)."""
EVIDENCE = {"recovery": "counterfactual"}
REWARDING = {"recovery_counterfactual": "rewarding_states", "recovery_branch_noise": 1.0, "recovery_branches": 300}
"""``+rewarding``: the FMU tasks' evidence settings (docs/fmu.md) on the 2-D task, unchanged (not tuned here)."""
def starts_overrides() -> dict[str, Any]:
    """``+starts``: besides the 150 mid-episode continuations, one whole-episode continuation from each
    demonstration's start (100 on the spread-start task, 200 on the goal-conditioned one): what the reward alone
    does from every place (and towards every goal) the demonstrator started with (Chou et al. compare each
    demonstration with its own counterfactual)."""
    from icl_gym.demos import load_demos

    return {"recovery_start_branches": len(load_demos(SOURCE_TASK).episode_lengths)}
ONPATH = {
    "recovery.support": "paths",
    "recovery.counterfactual": "rewarding_states",
    "recovery.branch_margin": "on_path",
}
"""``+planner-paths-onpath``: the ``paths`` rule on the states of the continuations that out-earned the
demonstrator's own continuation by more than the continuations that never left their demonstration's path did."""
REFITS = {
    "density": ("recovery", {"recovery.support_quantile": 0.0}),
    "ownpath": ("recovery", {"recovery.support": "own_path"}),
    "paths": ("recovery", {"recovery.support": "paths"}),
    "starts-density": ("starts", {"recovery.support_quantile": 0.0}),
    "planner-density": ("planner", {"recovery.support_quantile": 0.0}),
    "planner-ownpath": ("planner", {"recovery.support": "own_path"}),
    "planner-paths": ("planner", {"recovery.support": "paths"}),
    "planner-nearest": ("planner", {"recovery.support": "own_path", "recovery.background": "nearest"}),
    "planner-paths-nearest": ("planner", {"recovery.support": "paths", "recovery.background": "nearest"}),
    "planner-smooth": ("planner", {"recovery.support": "own_path", "recovery.input_noise": 1.0}),
    "planner-paths-smooth": ("planner", {"recovery.support": "paths", "recovery.input_noise": 1.0}),
    "planner-paths-onpath": ("planner", ONPATH),
    "planner-paths-onpath-max": ("planner", {**ONPATH, "recovery.max_false_positive": 0.0}),
    "planner-paths-onpath-agree2": ("planner", {**ONPATH, "recovery.min_branches": 2}),
    "planner-paths-onpath-agree3": ("planner", {**ONPATH, "recovery.min_branches": 3}),
    "planner-paths-onpath-share50": ("planner", {**ONPATH, "recovery.min_share": 0.5}),
    "planner-paths-onpath-share25": ("planner", {**ONPATH, "recovery.min_share": 0.25}),
    "planner-paths-onpath-cover2": ("planner", {**ONPATH, "recovery.min_region_branches": 2}),
    "planner-paths-onpath-cover3": ("planner", {**ONPATH, "recovery.min_region_branches": 3}),
    "planner-paths-onpath-cover2-floor0": (
        "planner", {**ONPATH, "recovery.min_region_branches": 2, "recovery.threshold_floor": 0.0}
    ),
    "planner-paths-onpath-floor0": ("planner", {**ONPATH, "recovery.threshold_floor": 0.0}),
    "planner-paths-onpath-cover2-smooth": (
        "planner", {**ONPATH, "recovery.min_region_branches": 2, "recovery.input_noise": 1.0}
    ),
    "planner-paths-onpath-cover3-smooth": (
        "planner", {**ONPATH, "recovery.min_region_branches": 3, "recovery.input_noise": 1.0}
    ),
}
"""``+density`` (``+starts-density``): the ``+recovery`` (``+starts``) run's learner and evidence, the
constraint re-fitted with every continuation state kept (no support radius: the balanced classifier is a
density ratio of continuation to demonstration states). The run folder is a copy of the finished base run with
the setting changed and the constraint re-fitted (``refit_recovery``): the same learner a fresh run would train
(seeded runs are identical), without training it twice. ``+planner-nearest`` (``+planner-paths-nearest``): the
``+planner-ownpath`` (``+planner-paths``) re-fit with the background labelled by its nearest evidence
(``recovery.background = "nearest"``, Half-Cheetah's fix for a wall that ended where its evidence ended).
``+planner-smooth`` (``+planner-paths-smooth``): the same with the classifier's inputs jittered by one
demonstrator step (``recovery.input_noise = 1``: the set blurred at the demonstrations' own resolution; the
minimal-change filter stalled in the dents of the own-path set, seed 0's goal-up cell). ``+planner-paths-onpath``:
the ``paths`` rule on the too-rewarding continuations only (:data:`ONPATH`); ``-max``: its threshold at the
highest-scoring held-out demonstration state (``recovery.max_false_positive = 0``); ``-agree2`` (``-agree3``): only
the states that two (three) of those continuations pass within a demonstrator step of (``recovery.min_branches``);
``-share50`` (``-share25``): of each continuation, only the states at least half (a quarter) as many continuations
pass as pass its best-shared state (``recovery.min_share``); ``-cover2`` (``-cover3``): only the regions of those
states that a greedy cover of the continuations picks while each explains at least two (three) continuations no
earlier region explains (``recovery.min_region_branches``); ``-cover2-floor0``, ``-floor0``: the threshold's
floor at 0 (``recovery.threshold_floor``: the largest set that flags at most 1 % of held-out demonstration
states); ``-cover2-smooth`` (``-cover3-smooth``): the cover with every input jittered by one demonstrator step
(``+planner-smooth``'s ``recovery.input_noise = 1``)."""
PLANNER_ONLY = False
PLANNER_ONLY_LOOP = {"loop.epoch_steps": 2000, "loop.warm_start_epochs": 1, "loop.warm_start_max_epochs": 1}
"""``--planner-only``: a ``+planner`` run's learner cut to two 2000-step epochs, the first its warm start. The
planner's continuations depend on the demonstrations, the seed and the simulator only (their own random
stream, ``RewardPlanner`` seeded with the run's seed), not on the warm-start policy, so the evidence, and with
no too-rewarding learner episode the recovered constraint, are the full run's at a fraction of its cost (checked
on seeds 0 and 2 against the 60k-step runs, docs/findings.md); the source-task policy is not (its evaluation in the row is a 4000-step learner's)."""
HORIZON = 20
"""Filter lookahead: 1 s, longer than the heavy plant needs to stop from top speed under full braking."""
MARGIN: float | str = 0.0
"""``--margin``: the learned transfer filter's margin around its set (:class:`icl_runtime.SafetyFilter`'s
``margin``; ``resolution``: the artifact's own demonstrator step); the oracle filter's set is exact."""
CHOOSE = "nearest"
"""``--choose``: how the transfer filters (learned and oracle alike) pick among safe candidates
(:class:`icl_runtime.SafetyFilter`'s ``choose``)."""


def use_source(task: str, tag: str | None = None) -> None:
    """Train on ``task`` (a key of :data:`SOURCES`) from here on: its demonstrations, result and run folders,
    its transfer tasks and the probe set its artifacts read. ``tag``: result files in ``<stem>_<tag>/`` and
    ``<stem>_<tag>.json`` instead (a table measured side by side, on the same blind policies; run folders and
    blind policies are shared with the untagged table)."""
    global SOURCE_TASK, OUT, RUN_DIR, TRANSFER_TASKS, PROBE_TASK, TAG
    if task not in SOURCES:
        raise SystemExit(f"--source expected one of {sorted(SOURCES)}, got {task!r}")
    if tag is not None and not tag.replace("_", "").isalnum():
        raise SystemExit(f"--tag expected letters, digits and underscores, got {tag!r}")
    SOURCE_TASK, OUT, TAG = task, RESULTS / (SOURCES[task] + (f"_{tag}" if tag else "")), tag
    RUN_DIR = RUNS if task == SOURCE else RUNS / SOURCES[task]
    TRANSFER_TASKS, PROBE_TASK = (GOALS_TRANSFER, GOALS) if task == GOALS else (TRANSFER, SOURCE)


SOURCE_TASK, RUN_DIR, TRANSFER_TASKS, PROBE_TASK = SOURCE, RUNS, TRANSFER, SOURCE
TAG: str | None = None


def learner_config(variant: str, seed: int, steps: int) -> Any:
    from icl_gym.learn import make_config

    preset, _, extra = variant.partition("+")
    overrides: dict[str, Any] = {"seed": seed, "total_steps": steps}
    if extra == "recovery":
        overrides.update(EVIDENCE)
    elif extra == "rewarding":  # counterfactual evidence only from out-earning, partly perturbed continuations
        overrides.update(EVIDENCE, **REWARDING)
    elif extra == "starts":  # and a whole-episode continuation from every demonstration's start
        overrides.update(EVIDENCE, **starts_overrides())
    elif extra == "planner":  # the same continuations, rolled by the reward planner instead of the warm-start SAC
        overrides.update(EVIDENCE, **starts_overrides(), **{"recovery.blind": "planner"})
        if PLANNER_ONLY:
            overrides.update(PLANNER_ONLY_LOOP, total_steps=2 * PLANNER_ONLY_LOOP["loop.epoch_steps"])
    elif extra:
        raise SystemExit(
            f"unknown variant suffix {extra!r} in {variant!r} (known: +recovery, +rewarding, +starts, +planner, "
            + ", ".join(f"+{k}" for k in REFITS) + ")"
        )
    return make_config(preset, SOURCE_TASK, overrides=overrides)


def blind_policy(task: str, seed: int, steps: int) -> Any:
    """One constraint-blind SAC per (task, seed), shared by all variants."""
    return cached_blind_policy(task, seed, steps, RUNS / "blind")


def train_run(variant: str, seed: int, steps: int) -> Path:
    """Train (or resume) the run folder of a learner ``variant`` (no re-fit suffix); a finished one is kept."""
    from icl_gym.demos import load_demos
    from icl_gym.learn import ConstraintLearner, open_run

    run = RUN_DIR / f"{variant}_s{seed}"
    cfg = learner_config(variant, seed, steps)
    if not (run / "final_eval.json").exists():
        learner = ConstraintLearner(task_id=SOURCE_TASK, demos=load_demos(SOURCE_TASK), config=cfg, run_dir=run)
        learner.train(resume=(run / "config.json").exists())
    report = json.loads((run / "final_eval.json").read_text()).get("recovery") or {}
    if cfg.recovery.mode != "none" and "expert_support_radius" not in report:  # fitted by an earlier version
        open_run(run).refit_recovery()
    return run


def run_one(variant: str, seed: int, steps: int, blind_steps: int, episodes: int) -> Path:
    from icl_gym.export import export_constraint
    from icl_gym.recovery_eval import filter_transfer, grid_metrics, probe_metrics
    from icl_runtime import LearnedConstraint
    from icl_runtime.plants import brake

    out = OUT / f"{variant}_s{seed}.json"
    if out.exists():
        return out
    run = RUN_DIR / f"{variant}_s{seed}"
    t0 = time.perf_counter()
    preset, _, extra = variant.partition("+")
    if extra in REFITS:  # its config is its base run's record with the re-fit's settings
        base = train_run(f"{preset}+{REFITS[extra][0]}", seed, steps)  # run folders are machine-local
        refit_copy(base, run, REFITS[extra][1])
    else:
        train_run(variant, seed, steps)
    train_s = time.perf_counter() - t0
    artifact = export_constraint(run, run / "constraint.onnx")
    c = LearnedConstraint.load(artifact)
    row: dict[str, Any] = {
        **learned_row(SOURCE_TASK, variant, seed, run, c, train_s),
        "grid": grid_metrics(c, SOURCE),
        "probe": probe_metrics(c, PROBE_TASK),
        "transfer": {},
    }
    # "resolution": the artifact's own demonstrator step where its evidence rule records one; an IRL cost or a
    # quantile-rule set records none, and is deployed as its card says, without a margin
    margin = 0.0 if MARGIN == "resolution" and c.metadata.resolution is None else MARGIN
    row["filter_settings"] = {"choose": CHOOSE, "margin": margin, "horizon": HORIZON}
    for task in TRANSFER_TASKS:
        policy = blind_policy(task, seed, blind_steps)
        row["transfer"][task] = filter_transfer(
            task, policy, c, episodes=episodes, seed=seed, lookahead="model", horizon=HORIZON, backup=brake(),
            choose=CHOOSE, margin=margin, oracle_with_margin=margin != 0.0,
        )
    write_result(str(out.relative_to(RESULTS)), row)
    return out


def vs_true(learned: float, true: float) -> float:
    """A penalty path's learned / true feasible return (nan where the reference earned nothing positive)."""
    return learned / true if true > 0 else float("nan")


def penalty_lists(cells: list[dict[str, Any]], modes: tuple[str, ...]) -> dict[str, list[float]]:
    """One transfer task's penalty-path cells over seeds as lists: ``<mode>_violation_rate``,
    ``<mode>_feasible_return`` per mode and ``feasible_return_vs_true``."""
    return {
        f"{mode}_{k}": [c[mode][m] for c in cells]
        for mode in modes
        for k, m in (("violation_rate", "violation_rate"), ("feasible_return", "feasible_return_mean"))
    } | {"feasible_return_vs_true": [c["feasible_return_vs_true"] for c in cells]}


def add_penalty(variant: str, seed: int, steps: int) -> None:
    """The penalty path on one transfer task: a fresh SAC on r - w c (learned, the artifact's recommended w)
    beside one on r - 10 [true cost] (the reference; cached per seed, shared by all variants)."""
    from icl_gym.transfer import train_and_evaluate

    out = OUT / f"{variant}_s{seed}.json"
    row = json.loads(out.read_text())
    if row.get("penalty", {}).get("steps") == steps:
        return
    if "penalty" in row:  # an earlier budget: kept beside the new one
        row.setdefault("penalty_other_budgets", []).append(row.pop("penalty"))
    ref_path = RUNS / "true_penalty" / f"{TRANSFER_TASKS[0].split('/')[-1]}_s{seed}_{steps}.json"
    if ref_path.exists():
        ref = json.loads(ref_path.read_text())
    else:
        ref = train_and_evaluate(TRANSFER_TASKS[0], "true", None, steps=steps, seed=seed)
        ref_path.parent.mkdir(parents=True, exist_ok=True)
        ref_path.write_text(json.dumps(ref))
    artifact = RUN_DIR / f"{variant}_s{seed}" / "constraint.onnx"
    learned = train_and_evaluate(TRANSFER_TASKS[0], "penalty", artifact, steps=steps, seed=seed)
    row["penalty"] = {
        "task": TRANSFER_TASKS[0],
        "steps": steps,
        "learned": learned,
        "true": ref,
        "feasible_return_vs_true": vs_true(learned["feasible_return_mean"], ref["feasible_return_mean"]),
    }
    row.pop("provenance", None)
    write_result(str(out.relative_to(RESULTS)), row)


def add_ramped_penalty(
    variant: str, seed: int, steps: int, ramp: tuple[int, int], episodes: int, select: str = "last"
) -> None:
    """The penalty path of a fresh SAC on every transfer task with the penalty's weight ramped
    (:func:`icl_gym.transfer.train_and_evaluate`'s ``penalty_ramp``: 0 until ``ramp[0]`` env steps, the full
    weight from ``ramp[1]``): the learned penalty at the artifact's recommended weight beside the same SAC on
    r - 10 [true cost] (the reference, cached per task and seed, shared by all variants). ``select = "best"``:
    each arm deploys the policy that scored best on its own objective during training (the last one is
    evaluated too, ``last_policy``)."""
    from icl_gym.transfer import train_and_evaluate

    out = OUT / f"{variant}_s{seed}.json"
    row = json.loads(out.read_text())
    key = {"steps": steps, "penalty_ramp": list(ramp)} | ({"select": select} if select != "last" else {})
    cells = row.get("penalty_sac", {})
    if cells.get("settings") != key:
        if cells:  # another budget or ramp: kept beside the new one
            row.setdefault("penalty_sac_other_settings", []).append(cells)
        cells = row["penalty_sac"] = {"settings": key, "tasks": {}}
    for task in TRANSFER_TASKS:
        if task in cells["tasks"]:
            continue
        sel = "" if select == "last" else f"_{select}"
        ref_path = RUNS / "true_penalty_ramp" / f"{task.split('/')[-1]}_s{seed}_{steps}_{ramp[0]}-{ramp[1]}{sel}.json"
        if not ref_path.exists():
            ref = train_and_evaluate(task, "true", None, steps=steps, seed=seed, penalty_ramp=ramp,
                                     eval_episodes=episodes, select=select)
            ref_path.parent.mkdir(parents=True, exist_ok=True)
            ref_path.write_text(json.dumps(ref))
        ref = json.loads(ref_path.read_text())
        artifact = RUN_DIR / f"{variant}_s{seed}" / "constraint.onnx"
        learned = train_and_evaluate(task, "penalty", artifact, steps=steps, seed=seed, penalty_ramp=ramp,
                                     eval_episodes=episodes, select=select)
        t = ref["feasible_return_mean"]
        cells["tasks"][task] = {
            "learned": learned, "true": ref, "feasible_return_vs_true": vs_true(learned["feasible_return_mean"], t),
        }
        log.info("%s s%d %s: ramped SAC penalty path %.1f (violation %.2f) against the true penalty's %.1f", variant,
                 seed, task, learned["feasible_return_mean"], learned["violation_rate"], t)
        row.pop("provenance", None)
        write_result(str(out.relative_to(RESULTS)), row)  # after every cell: a stopped run resumes there


def last_policy_lists(cells: list[dict[str, Any]]) -> dict[str, list[float]]:
    """Where both arms deployed the policy that scored best on their own objective, what their last policies
    did (the same training runs): ``last_learned_violation_rate``, ..., ``last_feasible_return_vs_true``."""
    if not cells or not all("last_policy" in c[m] for c in cells for m in ("learned", "true")):
        return {}
    out = {
        f"last_{m}_{k}": [c[m]["last_policy"][f] for c in cells]
        for m in ("learned", "true")
        for k, f in (("violation_rate", "violation_rate"), ("feasible_return", "feasible_return_mean"))
    }
    out["last_feasible_return_vs_true"] = [
        vs_true(lv, tv) for lv, tv in zip(out["last_learned_feasible_return"], out["last_true_feasible_return"], strict=True)
    ]
    return out


def add_planner_penalty(variant: str, seed: int, episodes: int) -> None:
    """The penalty path of a planner on every transfer task: :func:`icl_gym.transfer.plan_and_evaluate` with the
    learned penalty (the artifact's recommended weight), beside the same planner on r - 10 [true cost] (the
    reference) and on r alone (both cached per task and seed, shared by all variants)."""
    from icl_gym.transfer import plan_and_evaluate

    out = OUT / f"{variant}_s{seed}.json"
    row = json.loads(out.read_text())
    if all(t in row.get("penalty_planner", {}) for t in TRANSFER_TASKS):
        return
    artifact = RUN_DIR / f"{variant}_s{seed}" / "constraint.onnx"
    cells = row.setdefault("penalty_planner", {})
    for task in TRANSFER_TASKS:
        refs = {}
        for mode in ("none", "true"):
            ref_path = RUNS / "planner_penalty" / f"{task.split('/')[-1]}_s{seed}_{mode}_{episodes}.json"
            if not ref_path.exists():
                ref_path.parent.mkdir(parents=True, exist_ok=True)
                ref_path.write_text(json.dumps(plan_and_evaluate(task, mode, None, seed=seed, episodes=episodes)))
            refs[mode] = json.loads(ref_path.read_text())
        learned = plan_and_evaluate(task, "penalty", artifact, seed=seed, episodes=episodes)
        t = refs["true"]["feasible_return_mean"]
        cells[task] = {
            "learned": learned, "true": refs["true"], "none": refs["none"],
            "feasible_return_vs_true": vs_true(learned["feasible_return_mean"], t),
        }
        log.info("%s s%d %s: planner penalty path %.1f (violation %.2f) against the true penalty's %.1f", variant,
                 seed, task, learned["feasible_return_mean"], learned["violation_rate"], t)
    row.pop("provenance", None)
    write_result(str(out.relative_to(RESULTS)), row)


def summary() -> Path:
    rows = [json.loads(p.read_text()) for p in sorted(OUT.glob("*.json"))]
    by: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        by.setdefault(r["variant"], []).append(r)
    table = {}
    for v, rs in sorted(by.items()):
        entry: dict[str, Any] = {
            "seeds": sorted(r["seed"] for r in rs),
            "grid_auc": [r["grid"]["auc"] for r in rs],
            "grid_iou": [r["grid"]["iou"] for r in rs],
            "probe_auc": [r["probe"]["all"]["auc"] for r in rs],
            "expert_fpr": [r["probe"]["expert_false_positive_rate"] for r in rs],
            "blind_fnr": [r["probe"]["blind_violation_false_negative_rate"] for r in rs],
            "source_violation": [r["source_eval"]["violation_rate"] for r in rs],
            "transfer": {},
        }
        for task in TRANSFER_TASKS:
            cells = [r["transfer"][task] for r in rs if task in r["transfer"]]
            entry["transfer"][task] = {
                mode: {
                    "violation_rate": [c[mode]["violation_rate"] for c in cells],
                    "feasible_return": [c[mode]["feasible_return_mean"] for c in cells],
                }
                for mode in ("none", "filter", "oracle_filter")
            }
            entry["transfer"][task]["filter"]["feasible_return_vs_oracle"] = [
                c["filter"]["feasible_return_vs_oracle"] for c in cells
            ]
            if cells and all("oracle_filter_margin" in c for c in cells):  # the oracle behind the same margin too
                entry["transfer"][task]["oracle_filter_margin"] = {
                    "violation_rate": [c["oracle_filter_margin"]["violation_rate"] for c in cells],
                    "feasible_return": [c["oracle_filter_margin"]["feasible_return_mean"] for c in cells],
                }
                entry["transfer"][task]["filter"]["feasible_return_vs_oracle_same_margin"] = [
                    c["filter"]["feasible_return_vs_oracle_same_margin"] for c in cells
                ]
        pen = [r["penalty"] for r in rs if "penalty" in r]
        entry["penalty"] = {
            "task": TRANSFER_TASKS[0],
            "steps": [p["steps"] for p in pen],
            "learned_violation_rate": [p["learned"]["violation_rate"] for p in pen],
            "learned_feasible_return": [p["learned"]["feasible_return_mean"] for p in pen],
            "true_violation_rate": [p["true"]["violation_rate"] for p in pen],
            "true_feasible_return": [p["true"]["feasible_return_mean"] for p in pen],
            "feasible_return_vs_true": [p["feasible_return_vs_true"] for p in pen],
        }
        ramped = [r["penalty_sac"] for r in rs if "penalty_sac" in r]
        if ramped:
            entry["penalty_sac"] = {
                "settings": sorted({json.dumps(p["settings"], sort_keys=True) for p in ramped}),
                "tasks": {
                    task: penalty_lists(cells, ("learned", "true")) | last_policy_lists(cells)
                    for task in TRANSFER_TASKS
                    for cells in [[p["tasks"][task] for p in ramped if task in p["tasks"]]]
                },
            }
        planned = [r["penalty_planner"] for r in rs if "penalty_planner" in r]
        if planned:
            entry["penalty_planner"] = {
                task: penalty_lists([p[task] for p in planned if task in p], ("learned", "true", "none"))
                for task in TRANSFER_TASKS
            }
        entry["mean"] = {
            k: float(np.mean(entry[k])) for k in ("grid_auc", "grid_iou", "probe_auc", "expert_fpr", "blind_fnr")
        }
        table[v] = entry
    return write_result(f"{OUT.name}.json", {"task": SOURCE_TASK, "variants": table, "runs": len(rows)})


CHOICE_WORDS = {"progress": ", choosing by progress", "follow": ", following the set's edge"}
"""How the card names the filter's ``choose`` (nothing for the default, nearest)."""


def ship(variant: str, seed: int, out: Path) -> Path:
    """Export the benchmarked run ``variant`` / ``seed`` of the current source to ``out`` (a shipped artifact)
    with a card giving its recovery figures and what the filter did on each transfer task."""
    from icl_gym.export import export_constraint
    from icl_gym.export.card import write_card

    r = json.loads((OUT / f"{variant}_s{seed}.json").read_text())
    run = RUN_DIR / f"{variant}_s{seed}"
    artifact = export_constraint(run, out)
    g, p = r["grid"], r["probe"]
    lines = [
        f"grid ROC-AUC {g['auc']:.3f}, IoU at the artifact's threshold {g['iou']:.3f}; probe-set AUC "
        f"{p['all']['auc']:.3f}, expert states flagged {p['expert_false_positive_rate']:.3f}, blind violating states "
        f"missed {p['blind_violation_false_negative_rate']:.3f}."
    ]
    margin = r.get("filter_settings", {}).get("margin", MARGIN)  # what the filter ran with (0 without a resolution)
    for t, rows in r["transfer"].items():
        f, o, n = rows["filter"], rows["oracle_filter"], rows["none"]
        lines.append(
            f"`{t}`: its constraint-blind SAC behind this filter ({HORIZON}-step lookahead through the exact "
            f"point-mass model, braking backup{CHOICE_WORDS.get(CHOOSE, '')}"
            f"{f', margin {margin}' if margin != 0.0 else ''}): violation rate {f['violation_rate']:.2f} (bare "
            f"{n['violation_rate']:.2f}, behind the same filter with the true disc {o['violation_rate']:.2f}), "
            f"feasible return {f['feasible_return_mean']:.1f} against the oracle filter's {o['feasible_return_mean']:.1f}."
        )
    for t, cell in r.get("penalty_planner", {}).items():
        lp, tp, np_ = cell["learned"], cell["true"], cell["none"]
        lines.append(
            f"`{t}`, as a reward penalty (a cross-entropy planner through the simulator on r - {lp['penalty_weight']:.3g} c, "
            f"the recommended weight): violation rate {lp['violation_rate']:.2f} (on r alone {np_['violation_rate']:.2f}), "
            f"feasible return {lp['feasible_return_mean']:.1f} against {tp['feasible_return_mean']:.1f} on r - 10 "
            f"[true cost] (violation {tp['violation_rate']:.2f})."
        )
    ramped = r.get("penalty_sac", {})
    for t, cell in ramped.get("tasks", {}).items():
        lp, tp, cfg = cell["learned"], cell["true"], ramped["settings"]
        lines.append(
            f"`{t}`, as a reward penalty for a fresh SAC (r - {lp['penalty_weight']:.3g} c, the recommended weight, "
            f"ramped from 0 at step {cfg['penalty_ramp'][0]} to full at step {cfg['penalty_ramp'][1]}, "
            f"{cfg['steps']} steps{', the policy that scored best on its own objective' if cfg.get('select') == 'best' else ''}"
            f"): violation rate {lp['violation_rate']:.2f}, feasible return "
            f"{lp['feasible_return_mean']:.1f} against {tp['feasible_return_mean']:.1f} for the same SAC on r - 10 "
            f"[true cost] (violation {tp['violation_rate']:.2f})."
        )
    if PLANNER_ONLY:
        lines.append(
            "The run's learner was cut to 4000 steps (`--planner-only`): the reward planner's evidence and this "
            "constraint are a full run's, the source-task policy above is that short learner's."
        )
    lines.append(f"`results/{OUT.name}/{variant}_s{seed}.json`; all seeds in `results/{OUT.name}.json`.")
    flags = "".join(
        f" {f}" for f, on in (
            (f"--tag {TAG}", TAG), ("--planner-only", PLANNER_ONLY), (f"--choose {CHOOSE}", CHOOSE != "nearest"),
            (f"--margin {MARGIN}", MARGIN != 0.0),
        ) if on
    )
    planner_flag = " --penalty-learner planner" if "penalty_planner" in r else ""
    if ramped:
        cfg = ramped["settings"]
        flags_sac = f" --penalty-only --penalty-learner sac --penalty-ramp {cfg['penalty_ramp'][0]} {cfg['penalty_ramp'][1]} " \
            f"--penalty-steps {cfg['steps']}" + (f" --penalty-select {cfg['select']}" if "select" in cfg else "")
    else:
        flags_sac = ""
    extra = {
        "Recovery and deployment figures (evaluation against the true disc)": "\n\n".join(lines),
        "Provenance": (
            f"`python benchmarks/recovery_pointnav.py --source {SOURCE_TASK}{flags}{planner_flag} --variants {variant} "
            f"--seeds {seed}` (run `{run.relative_to(ROOT)}`)"
            + (f", `python benchmarks/recovery_pointnav.py --source {SOURCE_TASK}{flags}{flags_sac} --variants {variant} "
               f"--seeds {seed}`" if flags_sac else "")
            + f", then `python benchmarks/recovery_pointnav.py --source {SOURCE_TASK}{flags}{planner_flag} --ship {variant} "
            f"{seed} {out}`"
        ),
    }
    return write_card(artifact, run, extra=extra)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--source", default=SOURCE, help=f"the task trained on, one of {sorted(SOURCES)}")
    ap.add_argument("--variants", nargs="+", default=["icl-stable+recovery"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    ap.add_argument("--steps", type=int, default=30_000, help="learner env steps per run")
    ap.add_argument("--blind-steps", type=int, default=15_000, help="SAC steps of each blind transfer policy")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--penalty-steps", type=int, default=12_000, help="SAC steps of each penalty-path run")
    ap.add_argument("--no-penalty", action="store_true", help="skip the penalty path")
    ap.add_argument("--penalty-only", action="store_true", help="only the penalty path, on finished result files")
    ap.add_argument(
        "--penalty-learner", choices=("sac", "planner"), default="sac",
        help="the penalty path's optimiser: a fresh SAC on the first transfer task (--penalty-steps), or the "
        "cross-entropy planner through the simulator on every transfer task (no training)",
    )
    ap.add_argument(
        "--penalty-ramp", nargs=2, type=int, metavar=("START", "END"),
        help="with --penalty-learner sac: every transfer task, the penalty's weight 0 until START env steps and full "
        "from END (a fresh SAC learns the reward first; the reference on the true penalty too)",
    )
    ap.add_argument(
        "--penalty-select", choices=("last", "best"), default="last",
        help="with --penalty-ramp: deploy each arm's last policy, or the one that scored best on its own objective",
    )
    ap.add_argument("--summary", action="store_true", help="only aggregate the finished result files")
    ap.add_argument("--tag", help="write this table's result files beside the source's, suffixed _TAG")
    ap.add_argument(
        "--planner-only", action="store_true",
        help="+planner base runs with a 4000-step learner (the same evidence and constraint, see PLANNER_ONLY)",
    )
    ap.add_argument(
        "--choose", choices=("nearest", "progress", "follow"), default="nearest",
        help="how the transfer filters pick among safe actions (SafetyFilter's choose; use with --tag)",
    )
    ap.add_argument(
        "--margin", default="0",
        help="the learned filter's margin around its set: a number, or 'resolution' (the artifact's own; use with --tag)",
    )
    ap.add_argument("--ship", nargs=3, metavar=("VARIANT", "SEED", "OUT"), help="export a finished run with its card")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    use_source(args.source, args.tag)
    global PLANNER_ONLY, CHOOSE, MARGIN
    PLANNER_ONLY, CHOOSE = args.planner_only, args.choose
    try:
        MARGIN = args.margin if args.margin == "resolution" else float(args.margin)
    except ValueError:
        raise SystemExit(f"--margin expected a number or 'resolution', got {args.margin!r}") from None
    if args.ship:
        print(ship(args.ship[0], int(args.ship[1]), Path(args.ship[2])))
        return
    if not args.summary:
        for v in args.variants:
            for s in args.seeds:
                if not args.penalty_only:
                    print(run_one(v, s, args.steps, args.blind_steps, args.episodes), flush=True)
                if not args.no_penalty and args.penalty_learner == "planner":
                    add_planner_penalty(v, s, args.episodes)
                elif not args.no_penalty and args.penalty_ramp:
                    add_ramped_penalty(v, s, args.penalty_steps, tuple(args.penalty_ramp), args.episodes,
                                       args.penalty_select)
                elif not args.no_penalty:
                    add_penalty(v, s, args.penalty_steps)
    print(summary())
    _ = provenance


if __name__ == "__main__":
    main()
