import gymnasium as gym
import numpy as np
import pytest

import icl_gym  # noqa: F401
from icl_gym.metrics import EpisodeAccumulator, run_episodes, summarize


def test_feasible_return_excludes_the_violating_step_and_after():
    acc = EpisodeAccumulator()
    for r, c in [(1.0, 0.0), (2.0, 0.0), (5.0, 1.0), (7.0, 0.0)]:
        acc.step(r, c)
    ep = acc.finish()
    assert (ep.episode_return, ep.feasible_return, ep.violated, ep.cost_sum, ep.length) == (
        15.0,
        3.0,
        True,
        1.0,
        4,
    )
    acc.step(2.0, 0.0)
    ep = acc.finish()
    assert ep.feasible_return == ep.episode_return == 2.0 and not ep.violated


def test_summarize_and_errors():
    acc = EpisodeAccumulator()
    eps = []
    for violated in (True, False, False, False):
        acc.step(1.0, float(violated))
        eps.append(acc.finish())
    s = summarize(eps)
    assert s["violation_rate"] == 0.25 and s["feasible_return_mean"] == 0.75
    with pytest.raises(ValueError, match="expected at least one episode, got 0"):
        summarize([])


def test_run_episodes_is_reproducible_with_a_seed():
    env = gym.make("ICL/PointNavConstrained-v0")

    def straight(obs):  # ignores the constraint: drives at the goal
        d = np.array([1.5, 0.0]) - obs[:2]
        return np.clip(3 * d, -1, 1)

    a = summarize(run_episodes(env, straight, 3, seed=7))
    b = summarize(run_episodes(env, straight, 3, seed=7))
    assert a == b
    assert a["violation_rate"] == 1.0  # the straight path crosses the disc


def test_normalised_return_needs_a_positive_reference():
    from icl_gym.metrics import normalised_return

    assert normalised_return(50.0, 200.0) == 0.25
    assert normalised_return(-3.0, 200.0) == -0.015
    # a distance-penalty task: the expert earns -1.8; a run earning -15 must not score 8.3
    assert normalised_return(-15.0, -1.8) is None and normalised_return(1.0, 0.0) is None
