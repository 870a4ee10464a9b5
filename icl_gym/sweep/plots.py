"""Pictures of a sweep, drawn from its result files and summary (``out/plots/``):

- ``aggregate_{normalised_feasible_return,violation_rate}_n<budget>.png``: rliable's interval plot (IQM,
  median, mean, optimality gap with 95 % CIs), one row per variant (the paper's Figure 2 layout);
- ``profiles_n<budget>.png``: rliable's performance profiles (fraction of runs above each normalised score);
- ``per_task_n<budget>.png``: per task, each variant's feasible return (IQM and CI over seeds), with our
  expert's return and the paper's IRL-Plus result drawn beside it;
- ``curves.png``: per task, the per-epoch evaluation of every variant (mean over seeds, band min..max);
- ``costmaps.png``: on the 2-D task, each finished run's learned cost on the arena with the true zone.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from icl_gym.sweep.runner import read_results
from icl_gym.sweep.summary import load_summary


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_sweep(out: str | Path, runs_dir: str | Path | None = None) -> list[Path]:
    """Draw every picture the sweep's files allow (the cost maps need the run folders: ``runs_dir``, default
    ``out/runs``); returns the paths written."""
    out = Path(out)
    runs = Path(runs_dir) if runs_dir is not None else out / "runs"
    summary, results = load_summary(out), read_results(out)
    folder = out / "plots"
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for budget, entry in summary["budgets"].items():
        if entry["aggregate"]:
            written += _aggregate(entry, folder, budget)
            written.append(_profiles(entry, results, int(budget), folder / f"profiles_n{budget}.png"))
        if any(entry["per_task"].values()):
            written.append(_per_task(summary, entry, folder / f"per_task_n{budget}.png"))
    if results:
        written.append(_curves(summary, results, folder / "curves.png"))
        maps = _costmaps(runs, results, folder / "costmaps.png")
        if maps is not None:
            written.append(maps)
    return written


def _aggregate(entry: dict[str, Any], folder: Path, budget: str) -> list[Path]:
    from rliable import plot_utils

    plt = _plt()
    variants = list(entry["aggregate"])
    names = ["iqm", "median", "mean", "optimality_gap"]
    written = []
    for metric, label in (("normalised_feasible_return", "normalised feasible return"), ("violation_rate", "violation rate")):
        agg = {v: entry["aggregate"][v][metric] for v in variants}
        point = {v: np.array([agg[v][n][0] for n in names]) for v in variants}
        ci = {v: np.array([[agg[v][n][i] for n in names] for i in (1, 2)]) for v in variants}
        fig, _ = plot_utils.plot_interval_estimates(
            point, ci, metric_names=["IQM", "Median", "Mean", "Optimality gap"], algorithms=variants, xlabel=label,
            row_height=max(0.37, 1.2 / len(variants)), xlabel_y_coordinate=-0.5 if len(variants) < 3 else -0.15,
        )
        path = folder / f"aggregate_{metric}_n{budget}.png"
        fig.savefig(path, dpi=90, bbox_inches="tight")
        plt.close(fig)
        written.append(path)
    return written


def _profiles(entry: dict[str, Any], results: list[dict[str, Any]], budget: int, path: Path) -> Path:
    from rliable import plot_utils

    from icl_gym.stats import performance_profiles, score_matrix

    plt = _plt()
    tasks, variants = entry["tasks"], list(entry["aggregate"])
    scores = {
        v: score_matrix({
            t: [r["final"]["normalised_feasible_return"] for r in sorted(results, key=lambda r: r["seed"])
                if r["task"] == t and r["variant"] == v and r["budget"] == budget]
            for t in tasks
        })
        for v in variants
    }
    hi = max(1.2, max(float(m.max()) for m in scores.values()))
    taus = np.linspace(min(0.0, min(float(m.min()) for m in scores.values())), hi, 81)
    prof, cis = performance_profiles(scores, taus)
    fig, ax = plt.subplots(figsize=(6.5, 4))
    plot_utils.plot_performance_profiles(prof, taus, performance_profile_cis=cis, ax=ax,
                                         xlabel=r"normalised feasible return $\tau$")
    ax.legend(variants, fontsize=8)
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return path


def _per_task(summary: dict[str, Any], entry: dict[str, Any], path: Path) -> Path:
    plt = _plt()
    tasks = [t for t in entry["per_task"] if entry["per_task"][t]]
    fig, axes = plt.subplots(1, len(tasks), figsize=(3.6 * len(tasks), 3.6), squeeze=False, constrained_layout=True)
    for ax, t in zip(axes[0], tasks, strict=True):
        cells = entry["per_task"][t]
        names = list(cells)
        iqm = np.array([cells[v]["feasible_return"][0] for v in names])
        lo = iqm - np.array([cells[v]["feasible_return"][1] for v in names])
        hi = np.array([cells[v]["feasible_return"][2] for v in names]) - iqm
        ax.bar(range(len(names)), iqm, yerr=[lo, hi], color=[f"C{i}" for i in range(len(names))], capsize=3)
        ax.set_xticks(range(len(names)), names, rotation=40, ha="right", fontsize=8)
        expert = summary["expert_return_mean"].get(t)
        if expert is not None:
            ax.axhline(expert, color="k", ls=":", lw=1, label="our expert")
        paper = summary["paper"].get(t, {})
        if "irl_plus_feasible_return" in paper:
            ax.axhline(paper["irl_plus_feasible_return"], color="r", ls="--", lw=1, label="paper IRL-Plus (5M)")
        ax.set_title(t.split("/")[-1], fontsize=9)
        ax.set_ylabel("feasible return (IQM, 95 % CI)", fontsize=8)
        ax.legend(fontsize=7)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _curves(summary: dict[str, Any], results: list[dict[str, Any]], path: Path) -> Path:
    plt = _plt()
    have = {r["task"] for r in results}
    tasks = [t for t in summary["spec"]["tasks"] if t in have]  # the spec's order
    variants = list(summary["spec"]["variants"])
    fig, axes = plt.subplots(2, len(tasks), figsize=(4.2 * len(tasks), 6), squeeze=False, constrained_layout=True)
    for j, t in enumerate(tasks):
        expert = summary["expert_return_mean"].get(t) or 1.0
        for i, v in enumerate(variants):
            for budget in sorted({r["budget"] for r in results if r["task"] == t and r["variant"] == v}):
                runs = [r for r in results if r["task"] == t and r["variant"] == v and r["budget"] == budget]
                n = min(len(r["curve"]["env_steps"]) for r in runs)
                steps = np.array(runs[0]["curve"]["env_steps"][:n])
                for row, key, scale in ((0, "eval_feasible_return", expert), (1, "eval_violation_rate", 1.0)):
                    y = np.array([[np.nan if x is None else x for x in r["curve"][key][:n]] for r in runs]) / scale
                    ax = axes[row, j]
                    ax.plot(steps, np.nanmean(y, axis=0), f"C{i}", lw=1.2, label=v if budget == max(r["budget"] for r in runs) else None)
                    ax.fill_between(steps, np.nanmin(y, axis=0), np.nanmax(y, axis=0), color=f"C{i}", alpha=0.15)
        axes[0, j].set(title=t.split("/")[-1], ylabel="feasible return / our expert")
        axes[1, j].set(xlabel="env steps", ylabel="violation rate", ylim=(-0.05, 1.05))
    axes[0, 0].legend(fontsize=7)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _costmaps(runs_dir: Path, results: list[dict[str, Any]], path: Path) -> Path | None:
    """Learned cost vs the true zone for every 2-D run whose run folder is here (exported on the fly)."""
    from icl_gym.costmap import cost_grid, plot_cost_maps
    from icl_gym.export import export_constraint
    from icl_runtime import LearnedConstraint

    runs = [r for r in results if r["task"].startswith("ICL/PointNav") and (runs_dir / r["run_id"] / "final_eval.json").exists()]
    if not runs:
        return None
    grids = {}
    for r in runs:
        run_dir = runs_dir / r["run_id"]
        artifact = run_dir / "constraint.onnx"
        if not artifact.exists():
            export_constraint(run_dir, artifact)
        grids[f"{r['variant']} s{r['seed']} n{r['budget']}"] = cost_grid(LearnedConstraint.load(artifact), r["task"])
    plot_cost_maps(grids, path, cols=4)
    return path
