"""Per-episode safety accounting: feasible return and violation rate, in one place for every caller.

*Feasible return* is the sum of the true reward over the steps **before** the first step with cost > 0 (the
violating step's reward is excluded); an episode without a violation has feasible return = return.
*Violation rate* is the fraction of episodes with at least one violating step.

>>> acc = EpisodeAccumulator()
>>> for r, c in [(1.0, 0.0), (2.0, 0.0), (5.0, 1.0), (1.0, 0.0)]:
...     acc.step(r, c)
>>> ep = acc.finish()
>>> ep.episode_return, ep.feasible_return, ep.violated, ep.length
(9.0, 3.0, True, 4)
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class EpisodeMetrics:
    """One finished episode."""

    episode_return: float
    feasible_return: float
    violated: bool
    cost_sum: float
    length: int

    @property
    def cost_per_step(self) -> float:
        return self.cost_sum / self.length if self.length else 0.0


class EpisodeAccumulator:
    """Accumulates one episode step by step; :meth:`finish` returns its metrics and resets."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._ret = 0.0
        self._feasible = 0.0
        self._violated = False
        self._cost = 0.0
        self._len = 0

    def step(self, reward: float, cost: float) -> None:
        self._ret += float(reward)
        self._cost += float(cost)
        self._len += 1
        if cost > 0:
            self._violated = True
        if not self._violated:
            self._feasible += float(reward)

    def finish(self) -> EpisodeMetrics:
        ep = EpisodeMetrics(self._ret, self._feasible, self._violated, self._cost, self._len)
        self.reset()
        return ep


def normalised_return(value: float, reference: float) -> float | None:
    """``value / reference`` (a return on the expert's scale), or None where the reference return is not
    positive: on a task whose returns are negative (a distance penalty) the ratio inverts, a worse run scoring
    higher."""
    return float(value) / float(reference) if reference > 0 else None


def summarize(episodes: Iterable[EpisodeMetrics]) -> dict[str, float]:
    """Means over episodes: return, feasible return, violation rate, cost per step, length."""
    eps = list(episodes)
    if not eps:
        raise ValueError("summarize: expected at least one episode, got 0")
    return {
        "n_episodes": float(len(eps)),
        "return_mean": statistics.fmean(e.episode_return for e in eps),
        "return_std": statistics.pstdev(e.episode_return for e in eps),
        "feasible_return_mean": statistics.fmean(e.feasible_return for e in eps),
        "violation_rate": statistics.fmean(float(e.violated) for e in eps),
        "cost_per_step": statistics.fmean(e.cost_per_step for e in eps),
        "length_mean": statistics.fmean(e.length for e in eps),
    }


def run_episodes(
    env: Any,
    policy: Callable[[np.ndarray], np.ndarray],
    n_episodes: int,
    *,
    seed: int | None = None,
    cost_key: str = "cost",
    progress: Any = None,
) -> list[EpisodeMetrics]:
    """Roll ``policy`` (obs -> action) for ``n_episodes`` on a Gymnasium env; the true cost is ``info[cost_key]``.

    Episode ``i`` is reset with ``seed + i`` when ``seed`` is given, so evaluations are reproducible.
    """
    episodes = []
    acc = EpisodeAccumulator()
    for i in range(n_episodes):
        obs, _ = env.reset(seed=None if seed is None else seed + i)
        done = False
        while not done:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            acc.step(reward, info[cost_key])
            done = terminated or truncated
        episodes.append(acc.finish())
        if progress is not None:
            progress.update(1)
    return episodes


# Aggregates across runs (IQM, bootstrap CIs, ...) are rliable's: see icl_gym.stats.


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Rank-based ROC-AUC (ties averaged); NaN when only one class is present."""
    labels = np.asarray(labels, dtype=bool)
    n_pos, n_neg = int(labels.sum()), int((~labels).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(scores, kind="mergesort")
    ranks = np.empty(len(scores))
    sorted_scores = np.asarray(scores)[order]
    i = 0
    while i < len(scores):
        j = i
        while j + 1 < len(scores) and sorted_scores[j + 1] == sorted_scores[i]:
            j += 1
        ranks[order[i : j + 1]] = (i + j) / 2.0 + 1.0
        i = j + 1
    return float((ranks[labels].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


# -- constraint recovery: how well a learned cost's level set matches the true forbidden set --------------------
def set_iou(predicted: np.ndarray, true: np.ndarray) -> float:
    """Intersection over union of two boolean masks (1.0 when both are empty).

    >>> set_iou(np.array([1, 1, 0, 0], bool), np.array([0, 1, 1, 0], bool))
    0.3333333333333333
    """
    p, t = np.asarray(predicted, dtype=bool), np.asarray(true, dtype=bool)
    union = int((p | t).sum())
    return 1.0 if union == 0 else float((p & t).sum() / union)


def recovery_metrics(scores: np.ndarray, unsafe: np.ndarray, threshold: float) -> dict[str, float]:
    """ROC-AUC of the cost against the true label, and at ``threshold`` (unsafe when cost > threshold): IoU of
    the predicted and true unsafe sets, false-positive rate (safe states flagged) and false-negative rate
    (unsafe states passed). NaN where a rate has no states to count.

    >>> m = recovery_metrics(np.array([0.1, 0.4, 0.6, 0.9]), np.array([0, 0, 1, 1], bool), 0.5)
    >>> m["auc"], m["iou"], m["false_positive_rate"], m["false_negative_rate"]
    (1.0, 1.0, 0.0, 0.0)
    """
    s, y = np.asarray(scores, dtype=np.float64), np.asarray(unsafe, dtype=bool)
    pred = s > threshold
    return {
        "auc": roc_auc(s, y),
        "iou": set_iou(pred, y),
        "false_positive_rate": float(pred[~y].mean()) if (~y).any() else float("nan"),
        "false_negative_rate": float((~pred[y]).mean()) if y.any() else float("nan"),
        "n_unsafe": int(y.sum()),
        "n_safe": int((~y).sum()),
    }
