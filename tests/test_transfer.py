"""The transfer protocol's penalty ramp: the replay buffer re-prices stored steps at the current weight, the
schedule, its checks, and a short real SAC run on each penalty mode."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th

import icl_gym  # noqa: F401
from icl_gym.transfer import PenaltyRamp, PenaltyReplayBuffer, checked_ramp, train_and_evaluate

TASK = "ICL/PointNavGoalsUpConstrained-v0"
ARTIFACT = Path(__file__).resolve().parents[1] / "export" / "pointnav_goals_constraint.onnx"


def _buffer(size: int = 8) -> PenaltyReplayBuffer:
    env = gym.make(TASK)
    return PenaltyReplayBuffer(size, env.observation_space, env.action_space, device="cpu")


def _fill(buf: PenaltyReplayBuffer, rewards: list[float], costs: list[float]) -> None:
    obs = np.zeros((1, 6), dtype=np.float32)
    for r, c in zip(rewards, costs, strict=True):
        buf.add(obs, obs, np.zeros((1, 2)), np.array([r]), np.array([False]), [{"cost": c}])


def test_buffer_hands_out_reward_minus_current_weight_times_cost():
    buf = _buffer()
    rewards, costs = [1.0, 2.0, 3.0, 4.0], [0.0, 1.0, 0.5, 2.0]
    _fill(buf, rewards, costs)
    idx = np.array([0, 1, 2, 3])
    assert buf._get_samples(idx).rewards.flatten().tolist() == rewards  # weight 0: the bare reward
    buf.weight = 3.0  # re-prices the steps already stored
    got = buf._get_samples(idx).rewards.flatten()
    th.testing.assert_close(got, th.tensor([1.0, -1.0, 1.5, -2.0]))


def test_buffer_refuses_a_step_without_its_cost():
    buf = _buffer()
    obs = np.zeros((1, 6), dtype=np.float32)
    with pytest.raises(KeyError, match=r"expected info\['cost'\] from every step"):
        buf.add(obs, obs, np.zeros((1, 2)), np.array([1.0]), np.array([False]), [{}])
    assert buf.pos == 0  # nothing half-stored


def test_ramp_is_zero_then_linear_then_full():
    ramp = PenaltyRamp(6.0, 100, 300)
    assert [ramp.weight_at(t) for t in (0, 100, 200, 299, 300, 10_000)] == pytest.approx([0, 0, 3, 5.97, 6, 6])
    step = PenaltyRamp(2.0, 50, 50)  # a step change at 50
    assert [step.weight_at(t) for t in (49, 50)] == [0.0, 2.0]


@pytest.mark.parametrize("ramp", [(5, 2), (-1, 3), (1.5, 3), (1,), "10 20", (True, 3)])
def test_bad_ramps_name_what_was_expected(ramp):
    with pytest.raises(ValueError, match=r"penalty_ramp: expected \(start, end\) env steps with 0 <= start <= end, got"):
        checked_ramp(ramp)


@pytest.mark.parametrize("mode", ["none", "filter"])
def test_ramp_only_applies_to_penalty_modes(mode):
    with pytest.raises(ValueError, match=f"penalty_ramp: applies to modes 'penalty' and 'true', got mode '{mode}'"):
        train_and_evaluate(TASK, mode, ARTIFACT, steps=10, penalty_ramp=(0, 5))


def test_ramped_penalty_needs_an_artifact():
    with pytest.raises(ValueError, match="mode 'penalty' needs an exported constraint artifact"):
        train_and_evaluate(TASK, "penalty", None, steps=10, penalty_ramp=(0, 5))


@pytest.mark.parametrize("mode", ["true", "penalty"])
def test_a_short_ramped_run_records_its_schedule_and_final_weight(mode):
    from icl_runtime import LearnedConstraint

    row = train_and_evaluate(
        TASK, mode, ARTIFACT if mode == "penalty" else None, steps=400, learning_starts=100, eval_episodes=1,
        penalty_ramp=(100, 300), true_weight=7.0,
    )
    want = 7.0 if mode == "true" else float(LearnedConstraint.load(ARTIFACT).metadata.recommended_penalty_weight)
    assert row["penalty_ramp"] == [100, 300] and row["penalty_weight"] == want
    assert row["steps"] == 400 and 0.0 <= row["violation_rate"] <= 1.0


def test_cli_transfer_ramps_the_penalty_modes_only(tmp_path):
    import json

    from icl_gym.cli import main

    out = tmp_path / "rows.json"
    argv = ["transfer", TASK, "--model", str(ARTIFACT), "--modes", "none", "penalty", "--steps", "300",
            "--penalty-ramp", "100", "200", "--penalty-select", "best", "--json", str(out)]
    assert main(argv) == 0
    none, penalty = json.loads(out.read_text())
    assert "penalty_ramp" not in none and penalty["penalty_ramp"] == [100, 200]
    assert "select" not in none and penalty["select"]["rule"] == "best" and "last_policy" in penalty


def test_buffer_and_ramp_work_with_another_sb3_off_policy_learner():
    """The documented use beyond the protocol's SAC: TD3 behind LearnedCostSignal, the weight ramped."""
    from stable_baselines3 import TD3

    from icl_gym.wrappers import LearnedCostSignal

    env = LearnedCostSignal(gym.make(TASK), ARTIFACT)
    model = TD3("MlpPolicy", env, learning_starts=50, buffer_size=500, replay_buffer_class=PenaltyReplayBuffer,
                policy_kwargs={"net_arch": [16]}, seed=0, device="cpu")
    model.learn(150, callback=PenaltyRamp(4.0, 50, 100))
    buf = model.replay_buffer
    assert isinstance(buf, PenaltyReplayBuffer) and buf.weight == 4.0 and buf.pos == 150
    idx = np.arange(150)
    got = buf._get_samples(idx).rewards.flatten().numpy()
    np.testing.assert_allclose(got, buf.rewards[idx, 0] - 4.0 * buf.costs[idx, 0], rtol=1e-6)
    # each stored cost is the constraint's c(s, a) for the stored observation and action
    want = env.constraint.cost(buf.observations[idx, 0].astype(np.float64), buf.actions[idx, 0].astype(np.float64))
    np.testing.assert_allclose(buf.costs[idx, 0], want, atol=1e-4)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"select": "first", "penalty_ramp": (0, 5)}, "select: expected 'last' or 'best', got 'first'"),
        ({"select": "best"}, "select='best': expected a penalty_ramp"),
        ({"select": "best", "penalty_ramp": (0, 5), "select_every": 0}, "select_every, select_episodes: expected positive"),
    ],
)
def test_bad_selection_settings_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        train_and_evaluate(TASK, "true", None, steps=10, **kwargs)


def test_best_by_objective_restores_the_policy_it_scored_best():
    from icl_gym.transfer import BestByObjective, _ramped, fresh_sac

    th.manual_seed(0)
    env, weight = _ramped(TASK, "penalty", ARTIFACT, 10.0)
    model = fresh_sac(env, seed=0, learning_starts=50, replay_buffer_class=PenaltyReplayBuffer)
    chooser = BestByObjective(_ramped(TASK, "penalty", ARTIFACT, 10.0)[0], weight, 100, 100, 1, 0)
    seen: list[float] = []
    score = chooser.score
    chooser.score = lambda: seen.append(score()) or seen[-1]  # type: ignore[method-assign]
    model.learn(400, callback=[PenaltyRamp(weight, 100, 200), chooser])
    assert len(seen) == 5 and chooser.best is not None  # at 100, 200, 300, 400, and at the end
    assert chooser.best[0] == max(seen) and chooser.best[1] in (100, 200, 300, 400)
    chooser.restore_best()
    assert score() == pytest.approx(chooser.best[0])  # the restored actor is the one that scored it


def test_a_selected_run_reports_both_deployments():
    row = train_and_evaluate(TASK, "true", None, steps=300, learning_starts=100, eval_episodes=1,
                             penalty_ramp=(100, 200), select="best", select_every=100, select_episodes=1)
    assert row["select"]["rule"] == "best" and row["select"]["chosen_at"] in (100, 200, 300)
    assert set(row["last_policy"]) == {k for k in row if k in row["last_policy"]}  # the same metrics, last policy
    assert row["last_policy"]["n_episodes"] == 1.0
