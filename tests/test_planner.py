"""The constraint-blind reward planner (icl_gym/learn/planner.py) and its use as the counterfactual source."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from icl_gym.learn import ConfigError, make_config
from icl_gym.learn.planner import PlannerError, RewardPlanner

from conftest import TASK, TINY, fmu_skip_reason


def _episode(env: gym.Env, policy, seed: int) -> tuple[float, float]:
    o, _ = env.reset(seed=seed)
    ret = cost = 0.0
    while True:
        o, r, term, trunc, info = env.step(policy(o))
        ret, cost = ret + float(r), cost + float(info["cost"])
        if term or trunc:
            return ret, cost


def test_planner_leaves_the_simulator_as_it_found_it():
    env, twin = gym.make(TASK), gym.make(TASK)
    o, _ = env.reset(seed=3)
    twin.reset(seed=3)
    planner = RewardPlanner(env, candidates=6, horizon=4, iterations=2, seed=0)
    for _ in range(5):
        a = planner(o)
        assert env.action_space.contains(a.astype(np.float32))
        o, r, *_ = env.step(a)
        o_twin, r_twin, *_ = twin.step(a)
        np.testing.assert_array_equal(o, o_twin)  # the planning left no trace in the live simulator
        assert r == r_twin
    assert planner.sim_steps == 5 * 6 * 4 * 2


def test_planner_takes_the_rewarding_path_the_expert_refuses():
    """What the reward alone would do: straight through the forbidden disc, earning more than the
    demonstrator (the premise of counterfactual evidence); the scripted expert detours and never violates."""
    from icl_gym.demos.collect import scripted_expert

    env = gym.make(TASK)
    expert, _ = scripted_expert(TASK)
    e_ret, e_cost = _episode(env, expert, seed=0)
    p_ret, p_cost = _episode(env, RewardPlanner(env, candidates=8, horizon=8, iterations=2, seed=0), seed=0)
    assert e_cost == 0.0 and p_cost > 0.0
    assert p_ret > e_ret


def test_planner_refuses_what_it_cannot_plan_through():
    with pytest.raises(PlannerError, match="terminates on violation"):
        RewardPlanner(gym.make(TASK, terminate_on_violation=True))
    with pytest.raises(PlannerError, match="needs a MuJoCo env"):
        RewardPlanner(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="candidates: expected an integer >= 2, got 1"):
        RewardPlanner(gym.make(TASK), candidates=1)
    with pytest.raises(ValueError, match="horizon: expected an integer >= 1, got 0"):
        RewardPlanner(gym.make(TASK), horizon=0)
    with pytest.raises(PlannerError, match=r"penalty: expected a constraint with a cost\(obs, act\) method, got str"):
        RewardPlanner(gym.make(TASK), penalty="constraint.onnx")
    with pytest.raises(ValueError, match="penalty_weight: expected a finite number >= 0, got -1"):
        RewardPlanner(gym.make(TASK), penalty=_XCost(), penalty_weight=-1)


class _XCost:
    """A penalty for the invariant test: c(s', a) = x of the landed state plus the action's first component."""

    def cost(self, obs, act):
        return np.asarray(obs)[:, 0] + np.asarray(act)[:, 0]


def test_penalty_is_the_per_step_sum_of_the_landed_states_cost():
    """``_score`` with a penalty: the reward sum minus the weight times c summed over each candidate's simulated
    steps (the states they land in, the held action), scored in one batched call: the same as stepping each
    candidate by hand."""
    env = gym.make(TASK)
    env.reset(seed=1)
    plain = RewardPlanner(env, candidates=4, horizon=3, iterations=1, seed=0)
    pen = RewardPlanner(env, candidates=4, horizon=3, iterations=1, seed=0, penalty=_XCost(), penalty_weight=2.5)
    import mujoco

    u = env.unwrapped
    saved = np.empty(mujoco.mj_stateSize(u.model, plain.spec))
    mujoco.mj_getState(u.model, u.data, saved, plain.spec)
    acts = np.array([[1.0, 0.0], [-1.0, 0.5], [0.0, 0.0], [0.3, -0.7]])
    by_hand = []
    for a in acts:
        mujoco.mj_setState(u.model, u.data, saved, plain.spec)
        mujoco.mj_forward(u.model, u.data)
        total = 0.0
        for _ in range(3):
            o, r, *_ = u.step(a)
            total += r - 2.5 * (o[0] + a[0])
        by_hand.append(total)
    np.testing.assert_allclose(pen._score(saved, acts), by_hand, rtol=1e-6, atol=1e-6)
    assert not np.allclose(plain._score(saved, acts), by_hand)


def test_the_penalty_path_of_a_planner_goes_round_the_disc():
    """``plan_and_evaluate`` on a goal-observing transfer task with the shipped goal-conditioned constraint: the
    planner on r alone goes through the disc, with the learned penalty (its recommended weight) or the true one
    it goes round and reaches the goal (one episode each)."""
    from icl_gym.transfer import plan_and_evaluate

    task, art = "ICL/PointNavGoalsUpConstrained-v0", "export/pointnav_goals_constraint.onnx"
    rows = {m: plan_and_evaluate(task, m, art, seed=0, episodes=1, candidates=8) for m in ("none", "penalty", "true")}
    assert rows["none"]["violation_rate"] == 1.0 and rows["none"]["penalty_weight"] == 0.0
    from icl_runtime import LearnedConstraint

    assert rows["penalty"]["penalty_weight"] == LearnedConstraint.load(art).metadata.recommended_penalty_weight
    assert rows["true"]["penalty_weight"] == 10.0
    for m in ("penalty", "true"):
        assert rows[m]["violation_rate"] == 0.0 and rows[m]["feasible_return_mean"] > 100.0, rows[m]
        assert rows[m]["learner"] == "planner" and rows[m]["sim_steps"] == 200 * 8 * 8 * 2


def test_plan_and_evaluate_errors():
    from icl_gym.transfer import plan_and_evaluate

    with pytest.raises(ValueError, match=r"mode: expected one of \['none', 'penalty', 'true'\], got 'filter'"):
        plan_and_evaluate(TASK, "filter", None)
    with pytest.raises(ValueError, match="mode 'penalty' needs an exported constraint artifact"):
        plan_and_evaluate(TASK, "penalty", None)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"recovery_blind": "oracle"}, r"recovery.blind: expected one of \['policy', 'planner'\], got 'oracle'"),
        ({"recovery_planner": [1, 8, 2]}, r"recovery.planner: expected \(candidates >= 2.*got \[1, 8, 2\]"),
        ({"recovery_planner": [16, 0, 2]}, r"recovery.planner: .*got \[16, 0, 2\]"),
        ({"recovery_planner": [16, 8]}, r"recovery.planner: .*got \[16, 8\]"),
    ],
)
def test_planner_config_errors(overrides, message):
    with pytest.raises(ConfigError, match=message):
        make_config("icl-stable", TASK, overrides={"recovery": "counterfactual", **overrides})


def test_planner_evidence_in_a_run(tmp_path):
    """The planner rolls the counterfactuals: its continuations out-earn the demonstrator's (bags), its
    simulated steps are reported apart from the env steps, and the run exports a recovered constraint."""
    from icl_gym.demos import load_demos
    from icl_gym.learn import ConstraintLearner

    cfg = make_config(
        "icl-stable",
        TASK,
        overrides={**TINY, "recovery": "counterfactual", "recovery_blind": "planner", "recovery_planner": [8, 8, 1],
                   "recovery_counterfactual": "bags", "recovery_branches": 6, "recovery_horizon": 20,
                   "recovery_steps": 100},
    )
    result = ConstraintLearner(task_id=TASK, demos=load_demos(TASK), config=cfg, run_dir=tmp_path / "r",
                               progress=False).train()
    rep = result["recovery"]
    assert rep["blind"] == "planner"
    assert rep["planner_sim_steps"] == 8 * 8 * result["evidence_env_steps"]
    assert rep["n_counterfactual_bags"] >= 1


def test_planner_needs_a_mujoco_task(tmp_path):
    if fmu_skip_reason() is not None:
        pytest.skip(str(fmu_skip_reason()))
    from icl_gym.demos import load_demos
    from icl_gym.learn import ConstraintLearner

    task = "ICL/FmuCartConstrained-v0"
    cfg = make_config("icl-stable", task, overrides={"recovery": "counterfactual", "recovery_blind": "planner"})
    with pytest.raises(ConfigError, match="recovery.blind='planner' on ICL/FmuCartConstrained-v0: .*MuJoCo"):
        ConstraintLearner(task_id=task, demos=load_demos(task), config=cfg, run_dir=tmp_path / "r", progress=False)
