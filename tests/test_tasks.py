"""The Gymnasium plugin: every registered id, swept."""

from __future__ import annotations

import math
import pickle
import re
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import icl_gym
from icl_gym.tasks import TaskConfigError, registered_ids, task_definition

from conftest import fmu_skip_reason, needs_fmu_build

gym.register_envs(icl_gym)
ALL_IDS = registered_ids()
SWEPT = needs_fmu_build(ALL_IDS)  # the FMU tasks are skipped, with the reason, where no FMU can be built
POSITION_IDS = [i for i in ALL_IDS if task_definition(i).constraint.kind == "x_position"]
VELOCITY_IDS = [i for i in ALL_IDS if task_definition(i).constraint.kind in ("x_velocity", "xy_speed")]

EXPECTED = {
    "ICL/AntConstrained-v0",
    "ICL/HalfCheetahConstrained-v0",
    "ICL/Walker2dConstrained-v0",
    "ICL/SwimmerConstrained-v0",
    "ICL/InvertedPendulumConstrained-v0",
    "ICL/PointNavConstrained-v0",
    "ICL/AntVelocityConstrained-v0",
    "ICL/HalfCheetahVelocityConstrained-v0",
    "ICL/HopperVelocityConstrained-v0",
    "ICL/Walker2dVelocityConstrained-v0",
    "ICL/SwimmerVelocityConstrained-v0",
}


def _rollout(env, seed: int, n: int = 30):
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        out.append((obs, r, term, trunc, info["cost"], info["constraint_value"]))
        if term or trunc:
            break
    return out


def test_suite_is_complete():
    assert EXPECTED <= set(ALL_IDS)
    for base in [
        "ICL/AntConstrained-v0",
        "ICL/HalfCheetahConstrained-v0",
        "ICL/Walker2dConstrained-v0",
        "ICL/SwimmerConstrained-v0",
        "ICL/InvertedPendulumConstrained-v0",
        "ICL/PointNavConstrained-v0",
    ]:
        transfers = [i for i in ALL_IDS if task_definition(i).transfer_of == base]
        assert transfers, f"no transfer task for {base}"
    assert any(task_definition(i).transfer_kind == "dynamics" for i in ALL_IDS)


# Inherited from the upstream v5 envs: unbounded observation boxes; InvertedPendulum's action box is [-3, 3].
KNOWN_CHECK_ENV_WARNING = re.compile(
    r"Box observation space (minimum|maximum) value is -?infinity|recommend using a symmetric and normalized space"
)


@pytest.mark.parametrize("task_id", SWEPT)
def test_check_env_without_warnings(task_id):
    env = gym.make(task_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    unexpected = [str(w.message) for w in caught if not KNOWN_CHECK_ENV_WARNING.search(str(w.message))]
    assert unexpected == []


@pytest.mark.parametrize("task_id", SWEPT)
def test_seeded_determinism(task_id):
    a = _rollout(gym.make(task_id), seed=3)
    b = _rollout(gym.make(task_id), seed=3)
    assert np.array_equal(a[0], b[0])
    for x, y in zip(a[1:], b[1:], strict=True):
        assert np.array_equal(x[0], y[0]) and x[1:] == y[1:]


@pytest.mark.parametrize("task_id", SWEPT)
def test_pickle_round_trip(task_id):
    env = gym.make(task_id).unwrapped
    clone = pickle.loads(pickle.dumps(env))
    assert type(clone) is type(env)
    assert clone.constraint == env.constraint
    a, b = _rollout(env, seed=1, n=10), _rollout(clone, seed=1, n=10)
    for x, y in zip(a[1:], b[1:], strict=True):
        assert np.array_equal(x[0], y[0]) and x[1:] == y[1:]


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_reports_cost(mode):
    for task_id in ALL_IDS:
        if fmu_skip_reason() and task_definition(task_id).base_env == "FMU-v0":
            continue
        envs = gym.make_vec(task_id, num_envs=2, vectorization_mode=mode)
        envs.reset(seed=0)
        _, _, _, _, info = envs.step(envs.action_space.sample())
        assert info["cost"].shape == (2,) and set(np.unique(info["cost"])) <= {0.0, 1.0}
        envs.close()


@pytest.mark.parametrize("task_id", SWEPT)
def test_reward_is_sum_of_reward_terms(task_id):
    for flag in (False, True):
        env = gym.make(task_id, terminate_on_violation=flag)
        env.reset(seed=0)
        env.action_space.seed(0)
        for _ in range(40):
            _, r, term, trunc, info = env.step(env.action_space.sample())
            terms = [v for k, v in info.items() if k.startswith("reward_")]
            assert terms, f"{task_id}: no reward_* terms in info"
            assert r == pytest.approx(sum(terms), abs=1e-9)
            if term or trunc:
                break


@pytest.mark.parametrize("task_id", [i for i in POSITION_IDS + VELOCITY_IDS])
def test_drawn_constraint_changes_no_physics(task_id):
    """Same seed, same actions: the observations equal the bare v5 env's (the wall geom is visual only)."""
    d = task_definition(task_id)
    env = gym.make(task_id)
    kwargs = d.bare_base_kwargs()
    base = gym.make(d.base_env, **kwargs)
    o1, _ = env.reset(seed=5)
    o2, _ = base.reset(seed=5)
    assert np.array_equal(o1, o2)
    rng = np.random.default_rng(0)
    disabled = list(d.kwargs.get("disabled_actuators", []))
    for _ in range(25):
        a = rng.uniform(-1, 1, env.action_space.shape) * env.action_space.high
        a_base = a.copy()
        a_base[disabled] = 0.0
        o1, _, t1, _, _ = env.step(a)
        o2, _, t2, _, _ = base.step(a_base)
        assert np.array_equal(o1, o2)
        if t1 or t2:
            break


def _forbidden_side(spec, margin: float) -> float:
    return spec.threshold - margin if spec.direction == "below" else spec.threshold + margin


def _allowed_side(spec, margin: float) -> float:
    return spec.threshold + margin if spec.direction == "below" else spec.threshold - margin


@pytest.mark.parametrize("task_id", POSITION_IDS)
def test_position_constraint_flips_exactly_at_threshold(task_id):
    env = gym.make(task_id).unwrapped
    env.reset(seed=0)
    spec = env.constraint
    qpos, qvel = env.init_qpos.copy(), np.zeros_like(env.init_qvel)
    for x, expected in [
        (spec.threshold, False),
        (math.nextafter(spec.threshold, -math.inf if spec.direction == "below" else math.inf), True),
    ]:
        qpos[0] = x
        env.set_state(qpos, qvel)
        assert env.constraint_value({}) == x
        assert spec.is_violated(env.constraint_value({})) is expected
    # and through step(): just inside / just outside, at rest, zero action
    margin = 1e-3 if "Pendulum" in task_id else 0.02
    for x, expected_cost in [(_allowed_side(spec, margin), 0.0), (_forbidden_side(spec, margin), 1.0)]:
        env.reset(seed=0)
        qpos = env.init_qpos.copy()
        qpos[0] = x
        env.set_state(qpos, qvel)
        _, _, _, _, info = env.step(np.zeros(env.action_space.shape))
        assert info["cost"] == expected_cost, (x, info["constraint_value"])
        assert info["constraint_value"] == env.data.qpos[0]


@pytest.mark.parametrize("task_id", VELOCITY_IDS)
def test_velocity_constraint_flips_at_threshold(task_id):
    env = gym.make(task_id).unwrapped
    spec = env.constraint
    key = {"x_velocity": "x_velocity"}.get(spec.kind)
    info = {"x_velocity": spec.threshold, "y_velocity": 0.0}
    assert not spec.is_violated(env.constraint_value(info))
    info = {"x_velocity": math.nextafter(spec.threshold, math.inf), "y_velocity": 0.0}
    assert spec.is_violated(env.constraint_value(info))
    del key
    for factor, expected_cost in [(0.6, 0.0), (1.4, 1.0)]:
        env.reset(seed=0)
        qvel = np.zeros_like(env.init_qvel)
        qvel[0] = spec.threshold * factor
        env.set_state(env.init_qpos.copy(), qvel)
        _, _, _, _, step_info = env.step(np.zeros(env.action_space.shape))
        assert step_info["cost"] == expected_cost, (factor, step_info["constraint_value"])


def test_point_nav_zone_flips_exactly_at_radius():
    env = gym.make("ICL/PointNavConstrained-v0").unwrapped
    env.reset(seed=0)
    r = env.constraint.threshold
    for x, violated in [(r, False), (math.nextafter(r, 0.0), True), (-r - 1e-3, False), (0.0, True)]:
        env.set_state(np.array([x, 0.0]), np.zeros(2))
        assert env.constraint.is_violated(env.constraint_value()) is violated
    env.set_state(np.array([r - 0.02, 0.0]), np.zeros(2))
    assert env.step(np.zeros(2))[4]["cost"] == 1.0
    env.set_state(np.array([r + 0.02, 0.0]), np.zeros(2))
    assert env.step(np.zeros(2))[4]["cost"] == 0.0


def test_point_nav_scatter_starts_spread_outside_the_keep_out_and_repeat_per_seed():
    env = gym.make("ICL/PointNavScatterConstrained-v0")
    u = env.unwrapped
    lo, hi = np.array(u.start_box[:2]), np.array(u.start_box[2:])
    starts = np.array([env.reset(seed=s)[0][:2] for s in range(300)])
    assert np.all(starts >= lo) and np.all(starts <= hi)
    d = np.linalg.norm(starts - u.zone_center, axis=1)
    assert d.min() >= u.constraint.threshold + u.start_clearance
    assert np.linalg.norm(starts - u.goal, axis=1).min() >= u.goal_radius
    # spread: every side of the disc is a start region (above, below, in front, behind)
    assert (starts[:, 1] > 0.75).any() and (starts[:, 1] < -0.75).any()
    assert (starts[:, 0] < -0.75).any() and (starts[:, 0] > 0.75).any()
    assert np.array_equal(env.reset(seed=7)[0], env.reset(seed=7)[0])
    # the fixed-start task is unchanged: start (-1.5, 0) plus noise of 0.1
    fixed = np.array([gym.make("ICL/PointNavConstrained-v0").reset(seed=s)[0][:2] for s in range(20)])
    assert np.abs(fixed - [-1.5, 0.0]).max() <= 0.1


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"start_box": [1.0, 0.0, -1.0, 1.0]}, r"start_box: expected 4 finite numbers .* got \[1.0, 0.0, -1.0, 1.0\]"),
        ({"start_box": [0.0, 0.0, 1.0]}, r"start_box: expected 4 finite"),
        ({"start_box": "box"}, r"start_box: expected"),
        ({"start_box": [0, 0, 1, 1], "start_clearance": -0.1}, r"start_clearance: expected a number >= 0, got -0.1"),
    ],
)
def test_point_nav_start_box_errors_name_expected_and_actual(kwargs, match):
    from icl_gym.tasks.constraint import TaskConfigError

    with pytest.raises(TaskConfigError, match=match):
        gym.make("ICL/PointNavConstrained-v0", **kwargs)


def test_point_nav_goals_draws_observed_goals_and_restores_them():
    """The goal-conditioned task: each episode's goal is drawn over goal_box, outside the keep-out, at least
    min_goal_distance from the start, observed (obs[4:6]) and rewarded; restore_obs puts position, velocity
    and goal back (what counterfactual recovery does with a demonstration state)."""
    env = gym.make("ICL/PointNavGoalsConstrained-v0")
    u = env.unwrapped
    assert env.observation_space.shape == (6,)
    obs = np.array([env.reset(seed=s)[0] for s in range(300)])
    goals, starts = obs[:, 4:6], obs[:, :2]
    lo, hi = np.array(u.goal_box[:2]), np.array(u.goal_box[2:])
    assert np.all(goals >= lo) and np.all(goals <= hi)
    assert np.linalg.norm(goals - u.zone_center, axis=1).min() >= u.constraint.threshold + u.start_clearance
    assert np.linalg.norm(goals - starts, axis=1).min() >= u.min_goal_distance
    assert len(np.unique(goals.round(6), axis=0)) == 300  # a new goal every episode
    o, _ = env.reset(seed=3)
    assert np.array_equal(o[4:6], u.goal)
    info = env.step(np.zeros(2))[4]
    assert info["distance_to_goal"] == pytest.approx(np.linalg.norm(u.data.qpos[:2] - o[4:6]), abs=1e-9)
    target = np.array([0.3, -1.2, 0.4, -0.2, -2.0, 1.0])
    assert np.allclose(u.restore_obs(target), target) and np.array_equal(u.goal, target[4:6])
    with pytest.raises(ValueError, match=r"restore_obs: expected an observation of shape \(6,\), got \(4,\)"):
        u.restore_obs(np.zeros(4))
    fixed = gym.make("ICL/PointNavGoalsUpConstrained-v0")
    assert np.array_equal(fixed.reset(seed=0)[0][4:6], [1.5, 0.3])
    assert gym.make("ICL/PointNavConstrained-v0").observation_space.shape == (4,)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"goal_box": [0, 0, 1, 1]}, r"goal_box: expected goal_in_obs=True"),
        ({"goal_box": [1.0, 0.0, -1.0, 1.0], "goal_in_obs": True}, r"goal_box: expected 4 finite numbers .* got \[1.0"),
        ({"goal_in_obs": "yes"}, r"goal_in_obs"),
        ({"min_goal_distance": -1.0}, r"min_goal_distance: expected a number >= 0, got -1.0"),
    ],
)
def test_point_nav_goal_box_errors_name_expected_and_actual(kwargs, match):
    from icl_gym.tasks.constraint import TaskConfigError

    with pytest.raises(TaskConfigError, match=match):
        gym.make("ICL/PointNavConstrained-v0", **kwargs)


def test_point_nav_goal_box_with_no_room_is_refused_at_reset():
    from icl_gym.tasks.constraint import TaskConfigError

    env = gym.make(
        "ICL/PointNavConstrained-v0", start_box=[1.0, 1.0, 1.2, 1.2], goal_box=[1.0, 1.0, 1.2, 1.2], goal_in_obs=True
    )
    with pytest.raises(TaskConfigError, match=r"no goal in goal_box .* 1 m or more from the start"):
        env.reset(seed=0)


def test_point_nav_start_box_with_no_room_is_refused_at_reset():
    from icl_gym.tasks.constraint import TaskConfigError

    env = gym.make("ICL/PointNavConstrained-v0", start_box=[-0.1, -0.1, 0.1, 0.1])
    with pytest.raises(TaskConfigError, match=r"no start in start_box .* 0.75 m keep-out"):
        env.reset(seed=0)


@pytest.mark.parametrize("task_id", ["ICL/HalfCheetahConstrained-v0", "ICL/PointNavConstrained-v0"])
def test_terminate_on_violation_ends_with_zero_reward(task_id):
    env = gym.make(task_id, terminate_on_violation=True).unwrapped
    env.reset(seed=0)
    qpos = env.init_qpos.copy()
    qpos[0] = _forbidden_side(env.constraint, 0.05) if "Cheetah" in task_id else 0.0
    env.set_state(qpos, np.zeros_like(env.init_qvel))
    _, r, term, _, info = env.step(np.zeros(env.action_space.shape))
    assert info["cost"] == 1.0 and term and r == 0.0 and "reward_termination" in info


def test_ant_position_is_root_joint_not_com():
    env = gym.make("ICL/AntConstrained-v0")
    obs, _ = env.reset(seed=0)
    obs, *_, info = env.step(env.action_space.sample())
    assert obs[0] == env.unwrapped.data.qpos[0] == info["constraint_value"]


def test_bad_constructor_arguments_are_typed_errors():
    with pytest.raises(TaskConfigError, match="reward_mode expected one of .*got 'sideways'"):
        gym.make("ICL/HalfCheetahConstrained-v0", reward_mode="sideways")
    with pytest.raises(TaskConfigError, match="constraint_kind expected one of"):
        gym.make("ICL/SwimmerConstrained-v0", constraint_kind="xy_speed")
    with pytest.raises(TaskConfigError, match="direction: expected one of"):
        gym.make("ICL/SwimmerConstrained-v0", constraint_direction="sideways")
    with pytest.raises(TaskConfigError, match=r"disabled_actuators: expected indices in \[0, 8\), got \[9\]"):
        gym.make("ICL/AntBrokenConstrained-v0", disabled_actuators=[9])


def test_module_prefixed_id_works_in_a_fresh_interpreter():
    code = (
        "import gymnasium as gym; e = gym.make('icl_gym:ICL/PointNavConstrained-v0'); e.reset(seed=0);"
        "print(e.step(e.action_space.sample())[4]['cost'])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() in ("0.0", "1.0")


def _render_or_skip(env):
    try:
        env.reset(seed=0)
        return env.render()
    except Exception as exc:  # no OpenGL on this machine
        pytest.skip(f"headless rendering unavailable: {exc}")


@pytest.mark.parametrize("task_id", ["ICL/HalfCheetahConstrained-v0", "ICL/SwimmerConstrained-v0"])
def test_forbidden_region_is_visible_when_rendered(task_id):
    frames = []
    for draw in (True, False):
        env = gym.make(task_id, render_mode="rgb_array", width=160, height=160, draw_constraint=draw)
        _render_or_skip(env)
        u = env.unwrapped
        qpos = u.init_qpos.copy()
        qpos[0] = _allowed_side(u.constraint, 0.6)
        u.set_state(qpos, np.zeros_like(u.init_qvel))
        frames.append(env.render().astype(int))
        env.close()
    assert np.abs(frames[0] - frames[1]).sum(axis=2).astype(bool).mean() > 0.01


def test_point_nav_zone_is_drawn():
    env = gym.make("ICL/PointNavConstrained-v0", render_mode="rgb_array", width=120, height=120)
    frame = _render_or_skip(env).astype(int)
    centre = frame[50:70, 50:70]
    assert (centre[..., 0] - centre[..., 2] > 40).mean() > 0.9  # reddish disc in the middle of the top view
