"""Aggregate statistics over runs, through rliable (Agarwal et al., NeurIPS 2021): the field's implementation.

Scores are arranged as rliable wants them, one matrix per method of shape ``(n_runs, n_tasks)`` (runs are seeds;
every task needs the same number). :func:`interval_estimates` gives the point estimate and the stratified-bootstrap
CI of the IQM, median, mean and optimality gap; :func:`probability_of_improvement` and
:func:`performance_profiles` the rest of rliable's toolbox. The bootstrap is seeded per method (numpy's global
RNG, which rliable 1.2 draws from, is seeded before each method and restored after), so a method's CI does not
depend on which others are in the same call, and a reported figure can be recomputed exactly from the per-run
scores (``tests/test_stats.py`` does that for every committed result file).

Needs the ``stats`` extra (``pip install 'icl-gym[stats]'``: rliable, and pandas < 3 because rliable's
``arch < 8`` does not import with pandas 3).

>>> scores = {"a": np.array([[0.1, 0.5], [0.2, 0.6], [0.3, 0.7], [0.4, 0.8]])}
>>> est = interval_estimates(scores, reps=200)
>>> round(est["a"]["iqm"][0], 3)  # the middle half of the 8 scores: 0.3, 0.4, 0.5, 0.6
0.45
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np

AGGREGATES = ("iqm", "median", "mean", "optimality_gap")
"""The aggregate metrics of rliable, in the order :func:`interval_estimates` reports them."""

DEFAULT_REPS = 2000
"""Bootstrap replications. rliable's own default is 50000; 2000 keeps a 100-method summary to seconds, and the
CI bounds of our result files move by < 0.01 between the two (normalised scores)."""


class StatsError(ValueError):
    """Scores that cannot be aggregated (ragged, empty, non-finite) or the ``stats`` extra is missing."""


def _rliable() -> tuple[Any, Any]:
    try:
        from rliable import library, metrics
    except ImportError as exc:  # rliable missing, or arch failing under pandas 3
        raise StatsError(
            "rliable is needed for aggregate statistics: pip install 'icl-gym[stats]' "
            f"(import failed: {type(exc).__name__}: {exc})"
        ) from exc
    return library, metrics


@contextmanager
def _seeded(seed: int | None) -> Iterator[None]:
    """Run rliable with numpy's *global* RNG seeded, then restore it: rliable 1.2's stratified bootstrap draws
    its indices with ``np.random.choice`` and ignores the ``random_state`` it is given (which it still passes
    on to arch, where it is deprecated: one FutureWarning per call, silenced here)."""
    state = np.random.get_state()
    if seed is not None:
        np.random.seed(seed)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=FutureWarning, module=r"arch\..*")
            yield
    finally:
        np.random.set_state(state)


def score_matrix(per_task: Mapping[str, Sequence[float]]) -> np.ndarray:
    """``{task: [score per seed]}`` -> the ``(n_runs, n_tasks)`` matrix rliable reads (tasks in the given order).

    >>> score_matrix({"A": [1, 2], "B": [3, 4]}).tolist()
    [[1.0, 3.0], [2.0, 4.0]]
    """
    if not per_task:
        raise StatsError("score_matrix: expected at least one task, got none")
    counts = {task: len(v) for task, v in per_task.items()}
    if len(set(counts.values())) != 1 or 0 in counts.values():
        raise StatsError(f"score_matrix: every task needs the same number (> 0) of runs, got {counts}")
    m = np.array([np.asarray(v, dtype=np.float64) for v in per_task.values()]).T
    if not np.all(np.isfinite(m)):
        raise StatsError(f"score_matrix: scores must be finite, got {m.tolist()}")
    return m


def _aggregate_fns(metrics: Any, gamma: float, names: Sequence[str]) -> Callable[[np.ndarray], np.ndarray]:
    table = {
        "iqm": metrics.aggregate_iqm,
        "median": metrics.aggregate_median,
        "mean": metrics.aggregate_mean,
        "optimality_gap": lambda x: metrics.aggregate_optimality_gap(x, gamma),
    }
    chosen = [table[n] for n in names]

    def fn(x: np.ndarray) -> np.ndarray:
        return np.array([f(x) for f in chosen])

    return fn


def interval_estimates(
    scores: Mapping[str, np.ndarray],
    *,
    reps: int = DEFAULT_REPS,
    confidence: float = 0.95,
    seed: int = 0,
    gamma: float = 1.0,
    aggregates: Sequence[str] = AGGREGATES,
) -> dict[str, dict[str, list[float]]]:
    """Per method: ``{aggregate: [point, lower, upper]}`` for IQM, median, mean and optimality gap (below
    ``gamma``), with rliable's stratified-bootstrap percentile CI (runs resampled within each task)."""
    library, metrics = _rliable()
    if reps < 1 or not 0.0 < confidence < 1.0:
        raise StatsError(f"interval_estimates: expected reps >= 1 and confidence in (0, 1), got {reps}, {confidence}")
    fn = _aggregate_fns(metrics, gamma, aggregates)
    out: dict[str, dict[str, list[float]]] = {}
    for method, m in scores.items():
        m = np.asarray(m, dtype=np.float64)
        if m.ndim != 2 or m.size == 0:
            raise StatsError(f"interval_estimates: {method!r} expected an (n_runs, n_tasks) matrix, got {m.shape}")
        with _seeded(seed):
            point, interval = library.get_interval_estimates(
                {method: m}, fn, reps=reps, confidence_interval_size=confidence,
                random_state=np.random.RandomState(seed),
            )
        out[method] = {
            name: [float(point[method][i]), float(interval[method][0, i]), float(interval[method][1, i])]
            for i, name in enumerate(aggregates)
        }
    return out


def iqm_ci(
    per_task: Mapping[str, Sequence[float]], *, reps: int = DEFAULT_REPS, seed: int = 0
) -> list[float]:
    """``[IQM, lower, upper]`` of one method's scores ``{task: [score per seed]}`` (95 % stratified bootstrap)."""
    # the bootstrap's draws do not depend on what is computed per resample: the same CI as interval_estimates'
    return interval_estimates({"_": score_matrix(per_task)}, reps=reps, seed=seed, aggregates=("iqm",))["_"]["iqm"]


def probability_of_improvement(
    x: np.ndarray, y: np.ndarray, *, reps: int = DEFAULT_REPS, seed: int = 0
) -> list[float]:
    """``[P(X > Y), lower, upper]``: the chance a run of X beats a run of Y on a task, averaged over tasks
    (Mann-Whitney U), with rliable's stratified independent bootstrap CI."""
    library, metrics = _rliable()
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1]:
        raise StatsError(f"probability_of_improvement: expected two (runs, tasks) matrices, got {x.shape}, {y.shape}")
    with _seeded(seed):
        point, interval = library.get_interval_estimates(
            {"p": [x, y]}, lambda a, b: np.array([metrics.probability_of_improvement(a, b)]), reps=reps,
            random_state=np.random.RandomState(seed),
        )
    return [float(point["p"][0]), float(interval["p"][0, 0]), float(interval["p"][1, 0])]


def performance_profiles(
    scores: Mapping[str, np.ndarray], taus: np.ndarray, *, reps: int = DEFAULT_REPS
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """rliable's score distributions: the fraction of runs scoring above each ``tau``, with bootstrap CIs
    (``(profiles, cis)``, each ``{method: array}``)."""
    library, _ = _rliable()
    with _seeded(None):
        return library.create_performance_profile(
            {k: np.asarray(v, dtype=np.float64) for k, v in scores.items()}, np.asarray(taus), reps=reps
        )
