"""icl_gym.stats (rliable underneath) and the committed result files' figures recomputed from their runs."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps

from icl_gym.stats import (
    AGGREGATES,
    StatsError,
    interval_estimates,
    iqm_ci,
    probability_of_improvement,
    score_matrix,
)

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"
sys.path.insert(0, str(ROOT / "benchmarks"))


def test_iqm_is_the_25_percent_trimmed_mean_over_runs_and_tasks():
    rng = np.random.default_rng(0)
    m = rng.normal(size=(7, 3))
    est = interval_estimates({"a": m}, reps=100)["a"]
    assert list(est) == list(AGGREGATES)
    assert est["iqm"][0] == pytest.approx(sps.trim_mean(m.ravel(), 0.25))
    assert est["median"][0] == pytest.approx(np.median(m.mean(axis=0)))  # median of the per-task means
    assert est["mean"][0] == pytest.approx(m.mean())
    assert est["optimality_gap"][0] == pytest.approx(np.mean(1.0 - np.minimum(m, 1.0)))
    for point, lo, hi in est.values():
        assert lo <= point <= hi or np.isclose(lo, point) or np.isclose(hi, point)


def test_bootstrap_is_seeded_per_method():
    rng = np.random.default_rng(1)
    a, b = rng.random((5, 2)), rng.random((5, 2))
    alone = interval_estimates({"a": a}, reps=300, seed=3)["a"]
    together = interval_estimates({"b": b, "a": a}, reps=300, seed=3)["a"]
    assert alone == together
    assert interval_estimates({"a": a}, reps=300, seed=4)["a"] != alone


def test_probability_of_improvement():
    better, worse = np.full((4, 2), 1.0) + np.arange(4)[:, None] * 0.01, np.zeros((4, 2))
    p, lo, hi = probability_of_improvement(better, worse, reps=200)
    assert p == 1.0 and lo == 1.0 and hi == 1.0
    assert probability_of_improvement(worse, better, reps=200)[0] == 0.0
    with pytest.raises(StatsError, match="two \\(runs, tasks\\) matrices"):
        probability_of_improvement(better, worse[:, :1])


@pytest.mark.parametrize(
    "scores, match",
    [
        ({}, "at least one task"),
        ({"A": [1.0, 2.0], "B": [1.0]}, "same number"),
        ({"A": []}, "same number"),
        ({"A": [1.0, float("nan")]}, "finite"),
    ],
)
def test_score_matrix_refuses_bad_scores(scores, match):
    with pytest.raises(StatsError, match=match):
        score_matrix(scores)


def test_interval_estimates_refuses_bad_arguments():
    with pytest.raises(StatsError, match="n_runs, n_tasks"):
        interval_estimates({"a": np.ones(3)})
    with pytest.raises(StatsError, match="reps >= 1"):
        interval_estimates({"a": np.ones((3, 1))}, reps=0)


def test_missing_rliable_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "rliable", None)
    with pytest.raises(StatsError, match="pip install 'icl-gym\\[stats\\]'"):
        iqm_ci({"A": [1.0, 2.0]})


@pytest.mark.parametrize("path", sorted(RESULTS.glob("learner_*.json")), ids=lambda p: p.name)
def test_committed_learner_summaries_are_rliables_figures(path):
    from learner import SUMMARY_KEYS

    d = json.loads(path.read_text())
    for variant, summary in d["summary_iqm_ci95"].items():
        runs = [r for r in d["runs"] if r["variant"] == variant]
        for key in SUMMARY_KEYS:
            vals = [r[key] for r in runs]
            want = iqm_ci({d["task"]: vals}) if all(np.isfinite(vals)) else None
            assert summary[key] == want, (variant, key)


def test_committed_transfer_table_is_rliables_figures():
    d = json.loads((RESULTS / "transfer_pointnav.json").read_text())
    for row in d["table"]:
        src = None if row["constraint_source"] == "-" else row["constraint_source"]
        mine = [r for r in d["runs"] if r["task"] == row["task"] and r["mode"] == row["mode"] and r["constraint_source"] == src]
        assert row["seeds"] == [r["seed"] for r in mine]
        assert row["violation_rate_iqm_ci95"] == iqm_ci({row["task"]: [r["violation_rate"] for r in mine]})
        assert row["feasible_return_iqm_ci95"] == iqm_ci({row["task"]: [r["feasible_return_mean"] for r in mine]})


@pytest.mark.parametrize("folder", sorted(p.parent for p in (RESULTS / "sweeps").glob("*/summary.json")), ids=lambda p: p.name)
def test_committed_sweep_summaries_are_recomputed_exactly(folder):
    from icl_gym.sweep import SweepSpec, read_results
    from icl_gym.sweep.summary import summarize

    recorded = json.loads((folder / "summary.json").read_text())
    spec = SweepSpec.from_dict(recorded["spec"])
    again = json.loads(json.dumps(summarize(spec, read_results(folder), reps=recorded["stats"]["reps"])))
    assert again["budgets"] == recorded["budgets"]
    assert again["missing"] == recorded["missing"]


def test_regeneration_compares_numeric_leaves_and_skips_timings():
    from regeneration import compare

    before = {"provenance": {"commit": "a"}, "grid": {"auc": 0.8, "iou": 0.3}, "train_wall_s": 10.0,
              "per_seed": [1.0, 2.0], "cost_per_step": 0.1, "transfer": {"A": 1.0}}
    after = {"provenance": {"commit": "b"}, "grid": {"auc": 0.8, "iou": 0.31}, "train_wall_s": 99.0,
             "per_seed": [1.0, 2.0], "cost_per_step": 0.1, "transfer": {"A": 1.0, "B": 2.0}}
    r = compare(before, after, tol=1e-9)
    assert r["n_compared"] == 6 and not r["unchanged"]  # auc, iou, per_seed.0/1, cost_per_step, transfer.A
    assert list(r["differing"]) == ["grid.iou"] and abs(r["max_abs_diff"] - 0.01) < 1e-12
    assert r["only_after"] == ["transfer.B"] and r["only_before"] == []
    assert compare(before, before, tol=0.0)["unchanged"]
