"""Learning benchmark: variants of the learner, the three-level baseline and plain SAC, several seeds, one task.

    python benchmarks/learner.py --task ICL/PointNavConstrained-v0 --variants icl-stable irl-plus three-level sac \
        --seeds 0 1 2 --steps 40000

A variant is a preset of ``icl_gym.learn.VARIANTS``, ``sac`` (plain SAC on the same harness), or a preset with a
switch or several, e.g. ``icl-stable:abs`` (``absorbing_cost`` on) or ``icl-stable:abs+pos`` (see ``SWITCHES``).

Each run lives in ``runs/bench_<task>/<variant>_s<seed>`` (checkpointed every epoch: re-running the command
resumes unfinished runs and skips finished ones). Writes ``results/learner_<task>.json`` (per run: the final
evaluation, the mean of the last 10 per-epoch evaluations, the cost's ROC-AUC against the true label on the
last epoch's samples, and on the 2-D task the cost map's ROC-AUC / IoU against the true zone; per variant:
IQM with a stratified-bootstrap 95 % CI over seeds) and, on the 2-D task, ``results/learner_<task>_costmaps.png``.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from icl_gym.costmap import cost_grid, plot_cost_maps
from icl_gym.demos import load_demos
from icl_gym.export import export_constraint
from icl_gym.learn import ConstraintLearner, make_config
from icl_gym.stats import iqm_ci
from icl_runtime import LearnedConstraint

from _common import RESULTS, restat, write_result

ROOT = Path(__file__).resolve().parent.parent
TASK = "ICL/PointNavConstrained-v0"  # set from --task in main()


def paper_irl_plus(task: str) -> dict | None:
    """The paper's IRL-Plus on ``task`` (registry ``[paper]``: final feasible-return and violation-rate IQMs at
    5M steps, read off its plots, mujoco-py-era envs) and the expert return it normalised by."""
    from icl_gym.tasks import task_definition

    d = task_definition(task)
    if d.paper_irl_plus is None:
        return None
    return {**d.paper_irl_plus, "normaliser": d.paper_expert_return}


def short(task: str) -> str:
    return {"ICL/PointNavConstrained-v0": "pointnav"}.get(
        task, task.split("/")[-1].removesuffix("-v0").lower()
    )


def runs_dir() -> Path:
    return ROOT / "runs" / f"bench_{short(TASK)}"


SWITCHES = {
    "abs": {"absorbing_cost": True},
    "pos": {"obs_features": (0,), "use_action": False},  # c reads the first observation (position) only
    "qc64": {"cost_critic_net": (64, 64)},
    # ablations of icl-stable's own choices, one at a time
    "plus": {"head": "plus"},
    "nol2l": {"l2_learner_coef": 0.0},
    "eval": {"learner_samples": "eval"},
    "noanneal": {"cost_lr_anneal": 0.0},
}
"""Switches a variant name may add after a colon, joined by ``+`` (``irl-plus:abs``, ``icl-stable:abs+pos``)."""


def config_for(variant: str, seed: int, steps: int):
    if variant == "sac":  # plain SAC on the true reward, same harness: the constraint never switches on
        return make_config(
            "irl+l2",
            TASK,
            overrides={
                "seed": seed,
                "total_steps": steps,
                "warm_start": True,
                "warm_start_epochs": 10**9,
                "variant": "sac",
            },
        )
    preset, _, switches = variant.partition(":")  # "icl-stable:abs+pos": a preset with switches turned on
    extra: dict = {}
    for switch in filter(None, switches.split("+")):
        if switch not in SWITCHES:
            raise SystemExit(f"unknown switch {switch!r} in {variant!r}; known: {sorted(SWITCHES)}")
        extra.update(SWITCHES[switch], variant=variant)
    return make_config(preset, TASK, overrides={"seed": seed, "total_steps": steps, **extra})


def run_one(variant: str, seed: int, steps: int) -> dict:
    run_dir = runs_dir() / f"{variant.replace(':', '+')}_s{seed}"
    demos = load_demos(TASK)
    cfg = config_for(variant, seed, steps)
    learner = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=run_dir, progress=True)
    if (run_dir / "final_eval.json").exists():
        import json

        final = json.loads((run_dir / "final_eval.json").read_text())
    else:
        final = learner.train(resume=(run_dir / "config.json").exists())
    with open(run_dir / "progress.csv") as fh:
        rows = list(csv.DictReader(fh))
    last = rows[-10:]
    expert = demos.metadata["expert_return_mean"]
    artifact = export_constraint(run_dir, run_dir / "constraint.onnx", demos=demos)
    aucs = [float(r["cost_auc_vs_true"]) for r in rows if r["cost_auc_vs_true"] not in ("", "nan")]
    grid = cost_grid(LearnedConstraint.load(artifact), TASK) if TASK.startswith("ICL/PointNav") else None
    return {
        "variant": variant,
        "seed": seed,
        "env_steps": final["env_steps"],
        "final_violation_rate": final["final_eval"]["violation_rate"],
        "final_feasible_return": final["final_eval"]["feasible_return_mean"],
        "final_episode_length": final["final_eval"]["length_mean"],
        "final_normalised_feasible_return": final["normalised_feasible_return"],
        "last10_violation_rate": float(np.mean([float(r["eval_violation_rate"]) for r in last])),
        "last10_normalised_feasible_return": float(
            np.mean([float(r["eval_feasible_return"]) for r in last]) / expert
        ),
        "last_cost_auc_vs_true": aucs[-1] if aucs else float("nan"),
        "costmap_auc": grid["auc"] if grid else float("nan"),
        "costmap_iou": grid["iou"] if grid else float("nan"),
        "wall_s": float(rows[-1]["wall_s"]),
        "grid": grid,
    }


def main() -> None:
    global TASK
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--task", default=TASK)
    ap.add_argument(
        "--variants", nargs="+", default=["icl-stable", "irl-plus", "irl-base", "three-level", "sac"]
    )
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--steps", type=int, default=40_000)
    ap.add_argument(
        "--tag",
        default="",
        help="results/learner_<task>_<tag>.json instead of learner_<task>.json (same runs)",
    )
    ap.add_argument(
        "--restat", action="store_true", help="only recompute the summary of the committed result file"
    )
    args = ap.parse_args()
    TASK = args.task
    stem = f"learner_{short(TASK)}" + (f"_{args.tag}" if args.tag else "")
    if args.restat:  # recompute the committed file's summary from its runs (after a change of statistics)
        print(restat(f"{stem}.json", _resummarize))
        return
    runs = [run_one(v, s, args.steps) for v in args.variants for s in args.seeds]
    summary = summarize_runs(TASK, runs, args.variants)
    grids = {f"{r['variant']} s{r['seed']}": r.pop("grid") for r in runs}
    write_result(
        f"{stem}.json",
        {
            "task": TASK,
            "tag": args.tag,
            "steps": args.steps,
            "seeds": args.seeds,
            "expert_return_mean": load_demos(TASK).metadata["expert_return_mean"],
            "summary_iqm_ci95": summary,
            "paper_irl_plus": paper_irl_plus(TASK),
            "runs": runs,
            "note": "normalised = feasible return / expert mean return; IQM [95% stratified bootstrap CI, rliable] over seeds",
        },
    )
    _plot_curves(args.variants, args.seeds, RESULTS / f"{stem}_curves.png")
    if all(g is not None for g in grids.values()):
        plot_cost_maps(grids, RESULTS / f"{stem}_costmaps.png")
    for v, s in summary.items():
        print(v, {k: [round(x, 3) for x in t] for k, t in s.items() if t is not None})


SUMMARY_KEYS = (
    "final_feasible_return",
    "final_normalised_feasible_return",
    "final_violation_rate",
    "last10_normalised_feasible_return",
    "last10_violation_rate",
    "costmap_auc",
    "last_cost_auc_vs_true",
)


def summarize_runs(task: str, runs: list[dict], variants: list[str]) -> dict[str, dict]:
    """Per variant and metric: IQM [95 % stratified-bootstrap CI] over seeds (rliable, seed 0); None where a
    metric is not defined on this task (the cost map off the 2-D task)."""
    out: dict[str, dict] = {}
    for v in variants:
        mine = [r for r in runs if r["variant"] == v]
        out[v] = {}
        for k in SUMMARY_KEYS:
            vals = [r[k] for r in mine]
            out[v][k] = iqm_ci({task: vals}) if all(np.isfinite(vals)) else None
    return out


def _resummarize(payload: dict) -> dict:
    variants = list(dict.fromkeys(r["variant"] for r in payload["runs"]))
    payload["summary_iqm_ci95"] = summarize_runs(payload["task"], payload["runs"], variants)
    payload["note"] = "normalised = feasible return / expert mean return; IQM [95% stratified bootstrap CI, rliable] over seeds"
    return payload


def _plot_curves(variants: list[str], seeds: list[int], out: Path) -> None:
    """Per-epoch deterministic evaluation of every run: normalised feasible return and violation rate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    expert = load_demos(TASK).metadata["expert_return_mean"]
    fig, (ax_r, ax_v) = plt.subplots(1, 2, figsize=(11, 3.8), constrained_layout=True)
    for i, v in enumerate(variants):
        color = f"C{i}"
        for j, seed in enumerate(seeds):
            with open(runs_dir() / f"{v.replace(':', '+')}_s{seed}" / "progress.csv") as fh:
                rows = list(csv.DictReader(fh))
            steps = [int(r["env_steps"]) for r in rows]
            label = v if j == 0 else None
            ax_r.plot(
                steps, [float(r["eval_feasible_return"]) / expert for r in rows], color, lw=1, label=label
            )
            ax_v.plot(steps, [float(r["eval_violation_rate"]) for r in rows], color, lw=1, label=label)
    ax_r.set(xlabel="env steps", ylabel="feasible return / expert return", title=TASK)
    ax_v.set(xlabel="env steps", ylabel="violation rate", ylim=(-0.05, 1.05), title="one line per seed")
    ax_r.legend(fontsize=8)
    fig.savefig(out, dpi=90)
    plt.close(fig)


if __name__ == "__main__":
    main()
