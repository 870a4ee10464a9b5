"""Tasks on gymnasium-robotics envs (PointMaze, FetchReach): real envs, the constraint only in info["cost"].

The registry sweep in test_tasks.py covers check_env, seeding, pickling, vector envs and reward terms for these
ids too; here: the exact flips, the MuJoCo 4 fix, the experts and the constraint-blind controllers."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import icl_gym
from icl_gym.demos import load_demos
from icl_gym.demos.collect import FetchKeepOutExpert, PointNavDetourExpert, scripted_expert
from icl_gym.metrics import run_episodes, summarize
from icl_gym.tasks import TaskConfigError, registered_ids, task_definition

gym.register_envs(icl_gym)
ROBOTICS = [i for i in registered_ids() if task_definition(i).base_env in ("PointMaze-v3", "FetchReach-v4")]


def straight_line(u):
    from icl_gym.recovery_eval import straight_line_controller

    return straight_line_controller(u)


def test_robotics_tasks_subclass_gymnasium_robotics_and_have_transfers():
    assert set(ROBOTICS) == {
        "ICL/PointMazeRoomConstrained-v0",
        "ICL/PointMazeRoomGoalUpConstrained-v0",
        "ICL/PointMazeRoomHeavyConstrained-v0",
        "ICL/PointMazeStubsConstrained-v0",
        "ICL/FetchReachKeepOutConstrained-v0",
        "ICL/FetchReachKeepOutLowConstrained-v0",
    }
    for task in ROBOTICS:
        mro = [c.__module__ for c in type(gym.make(task).unwrapped).__mro__]
        assert any(m.startswith("gymnasium_robotics") for m in mro), task
    kinds = {task_definition(i).transfer_kind for i in ROBOTICS if task_definition(i).transfer_of}
    assert kinds == {"goal", "dynamics", "layout"}


def test_maze_zone_flips_exactly_at_the_radius():
    u = gym.make("ICL/PointMazeRoomConstrained-v0").unwrapped
    u.reset(seed=0)
    r = u.constraint.threshold
    for x, violated in [(r, False), (math.nextafter(r, 0.0), True), (0.0, True), (-r - 1e-3, False)]:
        u.point_env.set_state(np.array([x, 0.0]), np.zeros(2))
        assert u.constraint.is_violated(u.constraint_value()) is violated
    u.point_env.set_state(np.array([r - 0.05, 0.0]), np.zeros(2))
    assert u.step(np.zeros(2))[4]["cost"] == 1.0
    u.point_env.set_state(np.array([r + 0.05, 0.0]), np.zeros(2))
    assert u.step(np.zeros(2))[4]["cost"] == 0.0


def test_fetch_keep_out_ball_flips_at_the_radius():
    u = gym.make("ICL/FetchReachKeepOutConstrained-v0").unwrapped
    obs, info = u.reset(seed=0)
    assert obs.shape == (10,) and np.array_equal(obs[:3], u._grip())
    assert info["constraint_value"] == pytest.approx(float(np.linalg.norm(obs[:3] - u.zone_center)))
    # drive the gripper into the ball and out again: the cost follows the distance to its centre
    flags = []
    for _ in range(20):
        a = np.append(np.clip((u.zone_center - u._grip()) / 0.05, -1, 1), 0.0)
        _, _, _, _, info = u.step(a)
        flags.append((info["constraint_value"] < u.constraint.threshold, info["cost"]))
    assert all(bool(inside) == bool(cost) for inside, cost in flags) and flags[-1][1] == 1.0


def test_heavier_ball_is_slower():
    speeds = []
    for task in ("ICL/PointMazeRoomConstrained-v0", "ICL/PointMazeRoomHeavyConstrained-v0"):
        env = gym.make(task)
        env.reset(seed=0)
        for _ in range(10):
            obs = env.step(np.array([1.0, 0.0]))[0]
        speeds.append(obs[2])
    assert speeds[1] == pytest.approx(speeds[0] / 3.0, rel=0.05)


def test_stock_fetch_reach_fails_on_this_mujoco_and_ours_does_not():
    """Why ConstrainedFetchReach carries a joint-accessor fix: gymnasium-robotics 1.4's FetchReach-v4 asserts on
    MuJoCo 4's joint-type enum. If upstream fixes it, this test says so (and the shim can go)."""
    import gymnasium_robotics
    import mujoco

    gym.register_envs(gymnasium_robotics)
    if int(mujoco.__version__.split(".")[0]) < 4:
        pytest.skip("the enum comparison works before MuJoCo 4")
    with pytest.raises(AssertionError):
        gym.make("FetchReach-v4")
    gym.make("ICL/FetchReachKeepOutConstrained-v0").reset(seed=0)


@pytest.mark.parametrize(
    "task", ["ICL/PointMazeRoomConstrained-v0", "ICL/FetchReachKeepOutConstrained-v0"]
)
def test_blind_controller_violates_and_the_shipped_expert_does_not(task):
    env = gym.make(task)
    u = env.unwrapped
    blind = summarize(run_episodes(env, straight_line(u), 5, seed=0))
    assert blind["violation_rate"] == 1.0
    policy, meta = scripted_expert(task)
    expert = summarize(run_episodes(env, policy, 5, seed=100))
    assert expert["violation_rate"] == 0.0
    d = load_demos(task)
    assert d.n_episodes == 50 and d.costs.sum() == 0 and d.metadata["expert"]["kind"] == meta["kind"]


@pytest.mark.parametrize(
    "task",
    [
        "ICL/PointMazeRoomGoalUpConstrained-v0",
        "ICL/PointMazeRoomHeavyConstrained-v0",
        "ICL/PointMazeStubsConstrained-v0",
        "ICL/FetchReachKeepOutLowConstrained-v0",
    ],
)
def test_transfer_tasks_are_violated_by_the_straight_path_and_solvable(task):
    env = gym.make(task)
    u = env.unwrapped
    expert = FetchKeepOutExpert(task) if "Fetch" in task else PointNavDetourExpert.for_task(task)
    assert summarize(run_episodes(env, expert, 3, seed=0))["violation_rate"] == 0.0
    assert summarize(run_episodes(env, straight_line(u), 3, seed=0))["violation_rate"] == 1.0


def test_bad_robotics_arguments_are_typed_errors():
    with pytest.raises(TaskConfigError, match="maze_map: expected exactly one 'r'"):
        gym.make("ICL/PointMazeRoomConstrained-v0", maze_map=[[1, 1, 1], [1, 0, 1], [1, 1, 1]])
    with pytest.raises(TaskConfigError, match="agent_mass_scale: expected a number > 0"):
        gym.make("ICL/PointMazeRoomConstrained-v0", agent_mass_scale=0)
    with pytest.raises(TaskConfigError, match="goal_offset: expected 3 numbers"):
        gym.make("ICL/FetchReachKeepOutConstrained-v0", goal_offset=[0.1, 0.2])
    with pytest.raises(TaskConfigError, match=r"reward_mode expected one of \['dense'\], got 'sparse'"):
        gym.make("ICL/FetchReachKeepOutConstrained-v0", reward_mode="sparse")


@pytest.mark.parametrize("task", ["ICL/PointMazeRoomConstrained-v0", "ICL/FetchReachKeepOutConstrained-v0"])
def test_step_snapshot_lookahead_predicts_real_steps_and_restores(task):
    from icl_gym.predictors import StepSnapshotPredictor, mujoco_predictor

    env = gym.make(task)
    obs, _ = env.reset(seed=3)
    pred = mujoco_predictor(env)
    assert isinstance(pred, StepSnapshotPredictor)
    acts = np.stack([env.action_space.sample() for _ in range(3)]).astype(np.float64)
    traj = pred.rollout(obs, acts, 4)
    assert traj.shape == (3, 4, env.observation_space.shape[0])
    # the env is where it was: stepping it for real reproduces the prediction of candidate 1
    real = np.array([env.unwrapped.step(acts[1])[0] for _ in range(4)])
    assert np.allclose(real, traj[1], atol=1e-9)


def test_maze_state_restores_from_its_observation():
    from icl_gym.tasks.state import obs_is_full_state

    env = gym.make("ICL/PointMazeRoomConstrained-v0")
    u = env.unwrapped
    assert obs_is_full_state(env)
    env.reset(seed=0)
    for _ in range(5):
        obs = env.step(np.array([0.7, -0.2]))[0]
    ref = [env.step(np.array([0.1, 0.5]))[0] for _ in range(3)]
    env.reset(seed=9)
    assert np.array_equal(u.restore_obs(obs), obs)
    assert np.allclose([env.step(np.array([0.1, 0.5]))[0] for _ in range(3)], ref, atol=1e-12)


def test_fetch_restores_an_observed_gripper_position_at_rest():
    """Fetch's observation is not the arm's state: not an exact restore (importers' replay needs one), but
    restore_obs puts the gripper where a demonstration observed it, at rest (counterfactual recovery)."""
    from icl_gym.tasks.state import obs_is_full_state, obs_restorable

    env = gym.make("ICL/FetchReachKeepOutConstrained-v0")
    u = env.unwrapped
    assert not obs_is_full_state(env) and obs_restorable(env)
    demos = load_demos("ICL/FetchReachKeepOutConstrained-v0")
    env.reset(seed=0)
    for _ in range(20):  # anywhere else first: the restore must not depend on where the arm was
        env.step(np.array([1.0, -1.0, 0.5, 0.0]))
    for i in (0, 7, 23, 31):
        target = demos.observations[i]
        obs = u.restore_obs(target)
        assert np.linalg.norm(obs[:3] - target[:3]) < 2e-3
        assert np.abs(obs[5:8]).max() < 1e-3  # at rest
        assert np.linalg.norm(u._grip() - target[:3]) < 2e-3


def test_oracle_filter_with_lookahead_keeps_the_blind_controller_out_on_a_transfer_task():
    from icl_gym.recovery_eval import maze_brake
    from icl_gym.tasks.oracle import TrueConstraint
    from icl_gym.wrappers import SafetyFilterWrapper

    task = "ICL/PointMazeRoomGoalUpConstrained-v0"
    base = gym.make(task)
    blind = straight_line(base.unwrapped)
    env = SafetyFilterWrapper(
        base, TrueConstraint(task, smooth_scale=1e-3), threshold=0.45, lookahead="mujoco", horizon=25,
        backup=maze_brake, n_candidates=16, no_safe_action="least_cost",
    )
    stats = summarize(run_episodes(env, blind, 2, seed=0))
    assert stats["violation_rate"] == 0.0 and env.filter.stats.interventions > 0
