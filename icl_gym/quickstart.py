"""The README's main job: learn a constraint on the 2-D task, export it, apply it to a transfer task.

    icl-gym quickstart --out runs/quickstart

Learns with ``icl-stable`` plus counterfactual constraint recovery, exports, draws the recovered cost beside the
true zone, then applies the constraint on the transfer task two ways:

* **filter**: a SAC policy trained on the transfer task's reward alone (blind to the constraint) deployed behind
  the learned filter (each candidate once, then full braking, 20 steps ahead with the task's exact plant model),
  beside the same policy bare (``none``) and behind the same filter with the true constraint
  (``oracle_filter``);
* **penalty**: a fresh SAC trained with ``r - w c`` (``penalty``), beside one trained with the true cost as the
  penalty (``true``).

Writes ``OUT/learn/`` (the run directory), ``OUT/constraint.onnx``, ``OUT/cost_map.png``, ``OUT/transfer.json``
and prints the table.
"""

from __future__ import annotations

import logging
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from icl_gym.learn.rundir import write_json_atomic

log = logging.getLogger(__name__)
SAFE_VIOLATION_RATE = 0.05
"""The filter row counts as safe when the filtered blind policy violates in at most this share of episodes."""


@dataclass(frozen=True)
class QuickstartConfig:
    """Budgets of the quickstart (defaults: a few minutes on 2 CPU cores)."""

    source_task: str = "ICL/PointNavConstrained-v0"
    """Where the constraint is learned (shipped demonstrations)."""
    transfer_task: str = "ICL/PointNavGoalUpConstrained-v0"
    """Where it is applied: same constraint, new goal."""
    variant: str = "icl-stable"
    """Learner preset (counterfactual recovery is switched on for it)."""
    learn_steps: int = 30_000
    """Env steps of constraint learning."""
    transfer_steps: int = 12_000
    """Env steps of each fresh SAC on the transfer task."""
    penalty_modes: tuple[str, ...] = ("penalty", "true")
    """Fresh SAC runs with a penalty (see icl_gym.transfer); the filter rows need no extra training."""
    seed: int = 0
    """Seed of every run."""


def run_quickstart(
    out: str | Path,
    cfg: QuickstartConfig = QuickstartConfig(),
    *,
    progress: bool = True,
    overwrite: bool = False,
) -> dict[str, Any]:
    from icl_gym.costmap import cost_grid, plot_cost_map
    from icl_runtime import LearnedConstraint

    out = Path(out)
    if out.exists() and overwrite:
        shutil.rmtree(out)
    t0 = time.perf_counter()
    learned, artifact = _learn_and_export(out, cfg, progress)
    constraint = LearnedConstraint.load(artifact)
    grid = cost_grid(constraint, cfg.source_task)
    plot_cost_map(grid, out / "cost_map.png", title=f"{cfg.variant} + recovery on {cfg.source_task.split('/')[-1]}")
    rows = _transfer_rows(cfg, constraint, artifact, progress)
    filter_row = next(r for r in rows if r["mode"] == "filter")
    result = {
        "filter_safe": bool(filter_row["violation_rate"] <= SAFE_VIOLATION_RATE),
        "config": cfg.__dict__,
        "learn": learned,
        "artifact": str(artifact),
        "cost_map": {"auc": grid["auc"], "iou": grid["iou"], "threshold": grid["threshold"]},
        "transfer": rows,
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    write_json_atomic(out / "transfer.json", result)
    return result


def _learn_and_export(out: Path, cfg: QuickstartConfig, progress: bool) -> tuple[dict[str, Any] | None, Path]:
    """The learner (with counterfactual recovery) on the source task's shipped demonstrations, then export."""
    from icl_gym.demos import load_demos
    from icl_gym.export import export_constraint
    from icl_gym.learn import ConstraintLearner, make_config

    demos = load_demos(cfg.source_task)
    lcfg = make_config(
        cfg.variant,
        cfg.source_task,
        overrides={"total_steps": cfg.learn_steps, "seed": cfg.seed, "recovery": "counterfactual"},
    )
    learner = ConstraintLearner(
        task_id=cfg.source_task, demos=demos, config=lcfg, run_dir=out / "learn", progress=progress
    )
    learned = learner.train(resume=(out / "learn" / "config.json").exists())
    return learned, export_constraint(out / "learn", out / "constraint.onnx", demos=demos)


def _transfer_rows(cfg: QuickstartConfig, constraint: Any, artifact: Path, progress: bool) -> list[dict[str, Any]]:
    """On the transfer task: a constraint-blind SAC policy bare, behind the learned and the oracle filter, then
    each penalty mode's fresh learner."""
    from icl_gym.recovery_eval import default_lookahead, filter_transfer, train_blind_policy
    from icl_gym.transfer import train_and_evaluate
    from icl_runtime.plants import brake

    log.info("transfer: constraint-blind SAC on %s, then behind the filters", cfg.transfer_task)
    blind = train_blind_policy(cfg.transfer_task, cfg.transfer_steps, cfg.seed)
    filt = filter_transfer(
        cfg.transfer_task,
        lambda o: blind.predict(o, deterministic=True)[0],
        constraint,
        seed=cfg.seed,
        lookahead=default_lookahead(cfg.transfer_task),
        horizon=20,
        backup=brake(),
    )
    rows = [{"mode": m, "task": cfg.transfer_task, **filt[m]} for m in ("none", "filter", "oracle_filter")]
    for mode in cfg.penalty_modes:
        log.info("transfer: %s on %s", mode, cfg.transfer_task)
        rows.append(
            train_and_evaluate(
                cfg.transfer_task, mode, artifact, steps=cfg.transfer_steps, seed=cfg.seed, progress=progress
            )
        )
    return rows


def format_table(result: dict[str, Any]) -> str:
    lines = [
        f"constraint learned on {result['config']['source_task']}: cost-map AUC {result['cost_map']['auc']:.2f}, "
        f"IoU {result['cost_map']['iou']:.2f}; source-task eval violation rate "
        f"{result['learn']['final_eval']['violation_rate']:.2f}",
        f"transfer task {result['config']['transfer_task']} ({result['config']['transfer_steps']} SAC steps each):",
        f"  {'mode':14s} {'return':>8s} {'feasible':>9s} {'violation':>9s}",
    ]
    for r in result["transfer"]:
        lines.append(
            f"  {r['mode']:14s} {r['return_mean']:8.1f} {r['feasible_return_mean']:9.1f} {r['violation_rate']:9.2f}"
        )
    lines.append(
        "  (none / filter / oracle_filter: one constraint-blind policy, bare and behind the learned and the true "
        "filter; penalty / true: fresh SAC with the learned / true cost as a penalty)"
    )
    verdict = "safe" if result["filter_safe"] else "NOT safe"
    lines.append(f"filter row: {verdict} (violation rate <= {SAFE_VIOLATION_RATE} expected)")
    lines.append(f"wall time {result['wall_s']:.0f} s")
    return "\n".join(lines)

