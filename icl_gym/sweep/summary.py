"""Aggregate a sweep's result files with rliable: per task, per variant, and across tasks, beside the paper.

``summary.json`` (``schema_version`` 1), per budget:

- ``per_task[task][variant]``: IQM [95 % CI] over seeds of the feasible return, the normalised feasible return
  (by the demonstrations' expert) and the violation rate, and the seeds present;
- ``aggregate[variant]``: over the tasks where every variant in it has every seed (``tasks``; the variants in it,
  ``aggregate_variants``, are those with every run done when there are any (the reference among them or not), so
  a variant added to a finished sweep does not shrink the others' aggregate to the tasks it has reached; else
  all), rliable's IQM, median,
  mean and optimality gap with stratified-bootstrap CIs of the normalised feasible return (and of the return
  normalised by the *paper's* expert where every task has one), and of the violation rate;
- ``probability_of_improvement[variant]``: P(variant > reference) on normalised feasible return, with CI;
- ``paper[task]``: the paper's IRL-Plus figures on the task (registry ``[paper]``).

``missing`` lists the runs of the spec without a result file. Every figure is a deterministic function of the
result files (seeded bootstrap), so a test recomputes and compares them.
"""

from __future__ import annotations

import json
from importlib import metadata
from pathlib import Path
from typing import Any

from icl_gym.stats import DEFAULT_REPS, interval_estimates, iqm_ci, probability_of_improvement, score_matrix
from icl_gym.sweep.runner import read_results, write_json
from icl_gym.sweep.spec import SweepSpec

SUMMARY_SCHEMA = "icl-gym/sweep-summary"
SUMMARY_SCHEMA_VERSION = 1
BOOTSTRAP_SEED = 0


def _metric(r: dict[str, Any], name: str) -> float:
    """A final metric of a run (NaN where the result holds null: the matrix check then names it)."""
    v = r["final"].get(name)
    return float("nan") if v is None else float(v)


def summarize(spec: SweepSpec, results: list[dict[str, Any]], *, reps: int = DEFAULT_REPS) -> dict[str, Any]:
    """The summary of ``results`` (result records of ``spec``'s runs; others are ignored)."""
    from icl_gym.tasks import task_definition

    wanted = {k.run_id for k in spec.runs()}
    have = {r["run_id"]: r for r in results if r["run_id"] in wanted}
    per_budget = {
        str(b): _budget_entry(spec, [r for r in have.values() if r["budget"] == b], reps) for b in spec.budgets
    }
    paper = {}
    for t in spec.tasks:
        d = task_definition(t)
        if d.paper_expert_return:
            paper[t] = {"expert_return": d.paper_expert_return, **({f"irl_plus_{k}": x for k, x in (d.paper_irl_plus or {}).items()})}
    return {
        "schema": SUMMARY_SCHEMA,
        "schema_version": SUMMARY_SCHEMA_VERSION,
        "sweep": spec.name,
        "spec": spec.to_dict(),
        "n_results": len(have),
        "missing": sorted(wanted - set(have)),
        "stats": {
            "library": f"rliable {_version('rliable')}",
            "method": "stratified bootstrap over seeds within tasks, percentile CI",
            "confidence": 0.95,
            "reps": reps,
            "seed": BOOTSTRAP_SEED,
        },
        "budgets": per_budget,
        "paper": paper,
        "expert_return_mean": {t: _expert(have, t) for t in spec.tasks},
    }


def _budget_entry(spec: SweepSpec, rows: list[dict[str, Any]], reps: int) -> dict[str, Any]:
    """One budget's per-task cells, aggregate over the complete tasks and probability of improvement."""
    from icl_gym.tasks import task_definition

    variants = [v.name for v in spec.variants]
    cell = {
        (t, v): sorted((r for r in rows if r["task"] == t and r["variant"] == v), key=lambda r: r["seed"])
        for t in spec.tasks
        for v in variants
    }
    per_task: dict[str, Any] = {t: {} for t in spec.tasks}
    for (t, v), runs in cell.items():
        if runs:
            per_task[t][v] = {"seeds": [r["seed"] for r in runs]} | {
                m: iqm_ci({t: [_metric(r, m) for r in runs]}, reps=reps, seed=BOOTSTRAP_SEED)
                for m in ("feasible_return", "normalised_feasible_return", "violation_rate")
            }
    def done(t: str, v: str) -> bool:
        return len(cell[(t, v)]) == len(spec.seeds)

    finished = [v for v in variants if all(done(t, v) for t in spec.tasks)]
    if finished:
        variants = finished
    complete = [t for t in spec.tasks if all(done(t, v) for v in variants)]
    entry: dict[str, Any] = {
        "tasks": complete,
        "aggregate_variants": variants,
        "per_task": per_task,
        "aggregate": {},
        "probability_of_improvement": {},
    }
    if not complete:
        return entry
    metrics = ["normalised_feasible_return", "violation_rate"]
    if all(task_definition(t).paper_expert_return for t in complete):
        metrics.append("paper_normalised_feasible_return")
    mats = {
        m: {v: score_matrix({t: [_metric(r, m) for r in cell[(t, v)]] for t in complete}) for v in variants}
        for m in metrics
    }
    est = {m: interval_estimates(mm, reps=reps, seed=BOOTSTRAP_SEED) for m, mm in mats.items()}
    entry["aggregate"] = {v: {m: est[m][v] for m in est} for v in variants}
    if spec.reference is not None and spec.reference in variants:
        # on the feasible return itself: the pairwise comparisons within a task do not change under a scale the
        # two variants share, and variants that learned from different demonstration sets (a variant's own
        # ``demos``) do not share the "ours" normaliser, each run's own set's mean return
        x = {v: score_matrix({t: [_metric(r, "feasible_return") for r in cell[(t, v)]] for t in complete}) for v in variants}
        entry["probability_of_improvement"] = {
            v: probability_of_improvement(x[v], x[spec.reference], reps=reps, seed=BOOTSTRAP_SEED)
            for v in variants
            if v != spec.reference
        }
    return entry


def _expert(have: dict[str, dict[str, Any]], task: str) -> float | None:
    """The task's demonstrations' mean return; None when its variants learned from different sets (a variant's
    own ``demos``: each run's normalised return uses its own set's)."""
    vals = {r["expert_return_mean"] for r in have.values() if r["task"] == task}
    return float(next(iter(vals))) if len(vals) == 1 else None


def _version(pkg: str) -> str:
    try:
        return metadata.version(pkg)
    except metadata.PackageNotFoundError:
        return "?"


def write_summary(spec: SweepSpec, out: str | Path, *, reps: int = DEFAULT_REPS) -> dict[str, Any]:
    """Summarise ``out``'s result files into ``out/summary.json`` and return the summary; ``out/spec.json`` is
    rewritten with it, so the two always describe the same specification."""
    summary = summarize(spec, read_results(out), reps=reps)
    write_json(Path(out) / "summary.json", summary)
    write_json(Path(out) / "spec.json", spec.to_dict())
    return summary


def load_summary(out: str | Path) -> dict[str, Any]:
    return json.loads((Path(out) / "summary.json").read_text())
