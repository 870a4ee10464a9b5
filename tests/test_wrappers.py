"""Wrappers apply an exported constraint to any env whose spaces match, and refuse the others."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import icl_gym  # noqa: F401
from icl_gym.predictors import MujocoSnapshotPredictor
from icl_gym.wrappers import LearnedCostPenalty, LearnedCostSignal, SafetyFilterWrapper, TrueCostPenalty
from icl_runtime import LearnedConstraint, MetadataMismatchError

TRANSFER = "ICL/PointNavGoalUpConstrained-v0"


def test_penalty_subtracts_weight_times_cost(artifact):
    env = LearnedCostPenalty(gym.make(TRANSFER), artifact, weight=2.0)
    ref = gym.make(TRANSFER)
    c = LearnedConstraint.load(artifact)
    obs, _ = env.reset(seed=0)
    ref.reset(seed=0)
    for _ in range(20):
        a = np.array([0.7, -0.2])
        expected_c = c.cost(obs, a)
        obs, r, *_, info = env.step(a)
        _, r_ref, *_ = ref.step(a)
        assert info["learned_cost"] == pytest.approx(expected_c)
        assert r == pytest.approx(r_ref - 2.0 * expected_c)


def test_cost_signal_puts_learned_cost_in_info(artifact):
    env = LearnedCostSignal(gym.make(TRANSFER), artifact, threshold=0.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(2))
    assert info["cost"] in (0.0, 1.0) and "true_cost" in info and "learned_cost" in info
    assert info["cost"] == float(info["learned_cost"] > 0.0)


def test_filter_wrapper_reports_each_decision(artifact):
    env = SafetyFilterWrapper(gym.make(TRANSFER), artifact, threshold=-1.0)  # always falls back
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1.0, 1.0]))
    assert info["filter_active"] and info["filter_fallback"] and info["filter_action_change"] > 0
    assert env.filter.stats.fallbacks == 1


def test_wrappers_recreate_from_spec(artifact):
    env = gym.make(TRANSFER)
    wrapped = LearnedCostPenalty(env, str(artifact), weight=0.5)
    assert wrapped.spec.additional_wrappers[-1].kwargs == {"model": str(artifact), "weight": 0.5, "allow_other_task": False}


def test_mismatched_env_is_refused(artifact):
    for wrapper in (LearnedCostPenalty, LearnedCostSignal, SafetyFilterWrapper):
        with pytest.raises(MetadataMismatchError, match="learned on task 'ICL/PointNavConstrained-v0', which is neither"):
            wrapper(gym.make("ICL/SwimmerConstrained-v0"), artifact)
        with pytest.raises(MetadataMismatchError, match="observation size expected 4 \\(artifact\\), got 10"):
            wrapper(gym.make("ICL/SwimmerConstrained-v0"), artifact, allow_other_task=True)
    with pytest.raises(MetadataMismatchError, match="action bounds expected"):
        LearnedCostPenalty(_rescaled(gym.make(TRANSFER)), artifact)


def _rescaled(env):
    return gym.wrappers.RescaleAction(env, min_action=-2.0, max_action=2.0)


def test_true_cost_penalty():
    env = TrueCostPenalty(gym.make("ICL/PointNavConstrained-v0"), weight=10.0)
    env.reset(seed=0)
    env.unwrapped.set_state(np.zeros(2), np.zeros(2))
    _, r, *_, info = env.step(np.zeros(2))
    assert info["cost"] == 1.0
    assert r == pytest.approx(info["reward_progress"] + info["reward_goal"] + info["reward_ctrl"] - 10.0)


def test_mujoco_snapshot_predictor_predicts_and_restores():
    env = gym.make(TRANSFER)
    env.reset(seed=0)
    pred = MujocoSnapshotPredictor(env)
    u = env.unwrapped
    qpos, qvel = u.data.qpos.copy(), u.data.qvel.copy()
    acts = np.array([[1.0, 0.0], [-1.0, 0.5]])
    nxt = pred.predict(None, acts)
    assert np.array_equal(u.data.qpos, qpos) and np.array_equal(u.data.qvel, qvel)
    real, *_ = env.step(acts[1])
    np.testing.assert_allclose(nxt[1], real, atol=1e-12)


def test_filter_with_mujoco_lookahead_runs(artifact):
    """The MuJoCo lookahead simulates candidates in the live env and restores it: a filter that never
    intervenes leaves the trajectory bit for bit the unfiltered one; one that always does changes every action
    and says so; in between, each step passes exactly the proposals whose lookahead score is under the
    threshold."""
    def run(threshold):
        env = SafetyFilterWrapper(gym.make(TRANSFER), artifact, lookahead="mujoco", n_candidates=32, threshold=threshold)
        obs, _ = env.reset(seed=0)
        rng = np.random.default_rng(1)
        out = []
        for _ in range(15):
            a = rng.uniform(-1, 1, 2)
            score = env.filter.score(np.asarray(obs, np.float64), a[None])[0]
            obs, _, _, _, info = env.step(a)
            out.append((obs.copy(), info, score))
        return out

    ref_env = gym.make(TRANSFER)
    ref_env.reset(seed=0)
    rng = np.random.default_rng(1)
    ref = [ref_env.step(rng.uniform(-1, 1, 2).astype(ref_env.action_space.dtype))[0] for _ in range(15)]
    never = run(1e9)
    assert all(not info["filter_active"] for _, info, _ in never)
    assert all(np.array_equal(o, r) for (o, _, _), r in zip(never, ref, strict=True))
    always = run(-1e9)
    assert all(info["filter_active"] and info["filter_fallback"] for _, info, _ in always)
    mid_threshold = float(np.median([s for _, _, s in never]))
    for _, info, score in run(mid_threshold):
        assert info["filter_active"] == (score > mid_threshold)


def test_filter_transfer_with_a_margin_and_the_oracle_behind_the_same_margin():
    """The transfer protocol's cells with ``margin="resolution"``: the learned filter keeps the artifact's own
    step, the oracle keeps none, and with ``oracle_with_margin`` the oracle behind that same step is a further
    row with the learned filter's return against it; without a margin there is no such row."""
    from pathlib import Path

    from icl_gym.recovery_eval import filter_transfer
    from icl_runtime.plants import brake

    c = LearnedConstraint.load(Path(__file__).resolve().parent.parent / "export" / "pointnav_goals_constraint.onnx")
    task = "ICL/PointNavGoalsUpConstrained-v0"

    def policy(o):
        return np.clip(3.0 * (o[4:6] - o[:2]), -1.0, 1.0)  # straight at the goal, through the disc

    kw = dict(episodes=1, seed=0, lookahead="model", horizon=5, backup=brake(), n_candidates=16, choose="progress")
    rows = filter_transfer(task, policy, c, margin="resolution", oracle_with_margin=True, **kw)
    assert set(rows) == {"none", "filter", "oracle_filter", "oracle_filter_margin"}
    assert rows["filter"]["filter_margin"] == c.metadata.resolution > 0
    assert rows["oracle_filter"]["filter_margin"] == 0.0
    assert rows["oracle_filter_margin"]["filter_margin"] == c.metadata.resolution
    assert "feasible_return_vs_oracle_same_margin" in rows["filter"]
    plain = filter_transfer(task, policy, c, oracle_with_margin=True, **kw)
    assert "oracle_filter_margin" not in plain and plain["filter"]["filter_margin"] == 0.0
