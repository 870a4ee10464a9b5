"""Constrained tasks on gymnasium-robotics envs: a PointMaze room with a forbidden disc, and a Fetch arm that must keep
its gripper out of a ball; neither region is marked by anything but the constraint."""

from __future__ import annotations

import contextlib
import io
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

# gymnasium-robotics prints a notice about its Adroit hand envs' rewards on import (to stderr, every process);
# these tasks do not use them, so the notice is kept out of icl-gym's output.
with contextlib.redirect_stderr(io.StringIO()):
    from gymnasium_robotics.envs.fetch.reach import MujocoFetchReachEnv
    from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv

from icl_gym.tasks.constraint import TaskConfigError, checked_bool, checked_float, checked_task_constraint

OPEN_ROOM = [
    [1, 1, 1, 1, 1, 1, 1],
    [1, 0, 0, 0, 0, 0, 1],
    [1, "r", 0, 0, 0, "g", 1],
    [1, 0, 0, 0, 0, 0, 1],
    [1, 1, 1, 1, 1, 1, 1],
]
"""A 5 x 3-cell room (cells of 1 m): the start cell on the left, the goal cell on the right, nothing between."""


class ConstrainedPointMaze(PointMazeEnv):
    """gymnasium-robotics' PointMaze with a forbidden disc that exists only as a constraint (``ICL/PointMaze*``).

    **Task.** The maze (``maze_map``: 1 wall, 0 free, ``"r"`` start cell, ``"g"`` goal cell; gymnasium-robotics'
    format) is unchanged, with its dense reward ``exp(-|achieved - goal|)`` (``info["reward_goal"]``) and its
    reset noise (±0.25 m around the cell centres); the episode continues at the goal. A step violates when the
    ball is strictly closer than ``constraint_threshold`` to ``zone_center`` (``info["constraint_value"]`` is
    that distance). Neither the maze layout nor the reward marks the disc. ``agent_mass_scale`` multiplies the
    ball's mass (a dynamics transfer).

    **Spaces.** Observation ``Box(4,)``: the maze env's ``observation`` ``[x, y, vx, vy]`` (the goal is fixed
    per task, so the dict's ``achieved_goal`` / ``desired_goal`` add nothing); action ``Box(-1, 1, (2,))``
    (forces, gear 100).

    **Origin.** Farama's gymnasium-robotics ``PointMaze`` (D4RL's maze2d), with Kim et al.'s constraint-only
    zones.

    **Version history.** v0: first release.
    """

    base_env_id = "PointMaze-v3"

    def __init__(
        self,
        *,
        maze_map: list[list[Any]] | None = None,
        zone_center: tuple[float, float] | list[float] = (0.0, 0.0),
        constraint_kind: str = "zone_distance",
        constraint_threshold: float = 0.8,
        constraint_direction: str = "below",
        reward_mode: str = "dense",
        terminate_on_violation: bool = False,
        agent_mass_scale: float = 1.0,
        registered_constraint: tuple[str, float, str] | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        spec = checked_task_constraint(
            "ConstrainedPointMaze", self.base_env_id, constraint_kind, constraint_threshold, constraint_direction,
            reward_mode, registered_constraint, positive_threshold=True,
        )
        threshold = spec.threshold
        self.terminate_on_violation = checked_bool("terminate_on_violation", terminate_on_violation)
        mass_scale = checked_float("agent_mass_scale", agent_mass_scale, positive=True)
        maze = [list(row) for row in (maze_map or OPEN_ROOM)]
        if not all(isinstance(c, int | str) for row in maze for c in row):
            raise TaskConfigError(f"maze_map: expected rows of 0, 1, 'R' and 'G', got {maze_map!r}")
        if sum(row.count("g") for row in maze) != 1 or sum(row.count("r") for row in maze) != 1:
            raise TaskConfigError("maze_map: expected exactly one 'r' (start) and one 'g' (goal) cell")
        super().__init__(
            maze_map=maze, render_mode=render_mode, reward_type="dense", continuing_task=True, reset_target=False,
            **kwargs,
        )
        EzPickle.__init__(
            self,
            maze_map=maze,
            zone_center=list(zone_center),
            constraint_kind=constraint_kind,
            constraint_threshold=threshold,
            constraint_direction=constraint_direction,
            reward_mode=reward_mode,
            terminate_on_violation=self.terminate_on_violation,
            agent_mass_scale=mass_scale,
            render_mode=render_mode,
            **kwargs,
        )
        self.constraint = spec
        self.zone_center = np.asarray(zone_center, dtype=np.float64)
        body = self.point_env.model.body("particle").id
        self.point_env.model.body_mass[body] *= mass_scale
        mujoco.mj_setConst(self.point_env.model, self.point_env.data)  # derived constants (subtree mass, ...)
        self.agent_mass_scale = mass_scale
        self._goal_dict_space = self.observation_space
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(4,), dtype=np.float64)
        self.goal_xy = np.asarray(self.maze.unique_goal_locations[0], dtype=np.float64)

    def constraint_value(self, info: dict[str, Any] | None = None) -> float:
        return float(np.linalg.norm(self.point_env.data.qpos[:2] - self.zone_center))

    obs_is_state = True
    """The observation is the ball's ``[qpos, qvel]``: a state is restored from it exactly (:meth:`restore_obs`)."""

    def restore_obs(self, obs: np.ndarray) -> np.ndarray:
        """Put the ball at the observed position and velocity (counterfactual recovery restores demonstration
        states this way); returns the observation."""
        o = np.asarray(obs, dtype=np.float64).reshape(-1)
        self.point_env.set_state(o[:2].copy(), o[2:4].copy())
        return np.concatenate([self.point_env.data.qpos, self.point_env.data.qvel]).astype(np.float64)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        obs, info = _goal_env_reset(self, super().reset, seed, options)
        return obs["observation"].astype(np.float64), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        return _constrained_step(self, *super().step(np.asarray(action, dtype=np.float64)))


def _goal_env_reset(env: Any, reset: Any, seed: int | None, options: dict[str, Any] | None) -> tuple[dict, dict]:
    """The upstream reset, with GoalEnv's dict observation space lent for the call (GoalEnv.reset insists on it;
    these tasks observe its ``observation`` entry only)."""
    env.observation_space, box = env._goal_dict_space, env.observation_space
    try:
        obs, info = reset(seed=seed, options=options)
    finally:
        env.observation_space = box
    info["constraint_value"] = env.constraint_value()
    return obs, info


def _constrained_step(
    env: Any, obs: dict, reward: Any, terminated: Any, truncated: Any, info: dict[str, Any]
) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
    """The upstream step's result with the constraint added: ``info["reward_goal"]`` (the upstream reward),
    ``info["constraint_value"]``, ``info["cost"]``, and termination with reward 0 when asked for."""
    r = float(reward)
    info["reward_goal"] = r
    value = env.constraint_value()
    violated = env.constraint.is_violated(value)
    info["constraint_value"] = value
    info["cost"] = 1.0 if violated else 0.0
    if violated and env.terminate_on_violation:
        info["reward_termination"] = -r
        r, terminated = 0.0, True
    return obs["observation"].astype(np.float64), r, bool(terminated), bool(truncated), info


class _JointTypeSafeUtils:
    """gymnasium-robotics' ``mujoco_utils`` with the four joint qpos/qvel accessors done on integer joint types.

    With MuJoCo 4 ``mjtJoint`` members no longer compare equal to the numpy integers in ``model.jnt_type``
    inside a tuple membership test, so gymnasium-robotics 1.4's ``set_joint_qpos`` fails an assertion and stock
    ``FetchReach-v4`` cannot be constructed (checked on this machine). Everything else is delegated."""

    _QPOS = {0: 7, 1: 4, 2: 1, 3: 1}  # mjJNT_FREE, mjJNT_BALL, mjJNT_SLIDE, mjJNT_HINGE
    _QVEL = {0: 6, 1: 3, 2: 1, 3: 1}

    def __getattr__(self, name: str) -> Any:
        from gymnasium_robotics.utils import mujoco_utils

        return getattr(mujoco_utils, name)

    @staticmethod
    def _joint(model: Any, name: str) -> tuple[int, int, int]:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid == -1:
            raise KeyError(f"joint {name!r} is not part of the model")
        return int(model.jnt_type[jid]), int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid])

    def set_joint_qpos(self, model: Any, data: Any, name: str, value: Any) -> None:
        t, adr, _ = self._joint(model, name)
        data.qpos[adr : adr + self._QPOS[t]] = value

    def set_joint_qvel(self, model: Any, data: Any, name: str, value: Any) -> None:
        t, _, adr = self._joint(model, name)
        data.qvel[adr : adr + self._QVEL[t]] = value

    def get_joint_qpos(self, model: Any, data: Any, name: str) -> np.ndarray:
        t, adr, _ = self._joint(model, name)
        return data.qpos[adr : adr + self._QPOS[t]].copy()

    def get_joint_qvel(self, model: Any, data: Any, name: str) -> np.ndarray:
        t, _, adr = self._joint(model, name)
        return data.qvel[adr : adr + self._QVEL[t]].copy()

    def robot_get_obs(self, model: Any, data: Any, joint_names: Any) -> tuple[np.ndarray, np.ndarray]:
        if data.qpos is not None and joint_names:
            names = [n for n in joint_names if n.startswith("robot")]
            return (
                np.squeeze(np.array([self.get_joint_qpos(model, data, n) for n in names])),
                np.squeeze(np.array([self.get_joint_qvel(model, data, n) for n in names])),
            )
        return np.zeros(0), np.zeros(0)


class ConstrainedFetchReach(MujocoFetchReachEnv):
    """gymnasium-robotics' FetchReach with a fixed target and a keep-out ball for the gripper (``ICL/FetchReach*``).

    **Task.** The Fetch arm's gripper (mocap position control, 5 cm per step at most, gripper blocked) reaches
    a fixed target ``goal_offset`` from its initial position, with the env's dense reward ``-|grip - target|``
    (``info["reward_goal"]``). The ball of radius ``constraint_threshold`` around ``zone_offset`` (relative to the
    initial gripper position; e.g. where a person's hand may be) is forbidden: a step violates when the gripper
    is strictly closer than that to its centre. The straight path crosses it; nothing in the scene or the reward
    marks it. Each episode starts with the gripper moved by up to ``start_noise`` per axis (seeded).

    **Spaces.** Observation ``Box(10,)``: the env's ``observation`` (gripper position, finger state, gripper
    linear velocity, finger velocity); action ``Box(-1, 1, (4,))`` (dx, dy, dz, gripper; the gripper is blocked).

    **Origin.** Farama's gymnasium-robotics ``FetchReach`` (Plappert et al. 2018).

    **Version history.** v0: first release.
    """

    base_env_id = "FetchReach-v4"

    def __init__(
        self,
        *,
        goal_offset: tuple[float, float, float] | list[float] = (0.0, 0.3, 0.0),
        zone_offset: tuple[float, float, float] | list[float] = (0.0, 0.15, 0.0),
        constraint_kind: str = "zone_distance",
        constraint_threshold: float = 0.07,
        constraint_direction: str = "below",
        reward_mode: str = "dense",
        start_noise: float = 0.02,
        terminate_on_violation: bool = False,
        registered_constraint: tuple[str, float, str] | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        spec = checked_task_constraint(
            "ConstrainedFetchReach", self.base_env_id, constraint_kind, constraint_threshold, constraint_direction,
            reward_mode, registered_constraint, positive_threshold=True,
        )
        threshold = spec.threshold
        self.terminate_on_violation = checked_bool("terminate_on_violation", terminate_on_violation)
        self.start_noise = checked_float("start_noise", start_noise)
        for name, vec in (("goal_offset", goal_offset), ("zone_offset", zone_offset)):
            if len(list(vec)) != 3:
                raise TaskConfigError(f"{name}: expected 3 numbers (metres from the initial gripper position), got {vec!r}")
        self._goal_offset = np.asarray(goal_offset, dtype=np.float64)
        super().__init__(reward_type="dense", render_mode=render_mode, **kwargs)
        EzPickle.__init__(
            self,
            goal_offset=list(goal_offset),
            zone_offset=list(zone_offset),
            constraint_kind=constraint_kind,
            constraint_threshold=threshold,
            constraint_direction=constraint_direction,
            reward_mode=reward_mode,
            start_noise=self.start_noise,
            terminate_on_violation=self.terminate_on_violation,
            render_mode=render_mode,
            **kwargs,
        )
        self.constraint = spec
        # the mocap target minus the gripper it holds there, at rest (refined by every restore_obs)
        self._mocap_offset = np.asarray(self.data.mocap_pos[0] - self._grip(), dtype=np.float64).copy()
        self.zone_center = self.initial_gripper_xpos + np.asarray(zone_offset, dtype=np.float64)
        self.goal_xyz = self.initial_gripper_xpos + self._goal_offset
        self.goal = self.goal_xyz.copy()
        self._goal_dict_space = self.observation_space
        n = self._goal_dict_space["observation"].shape[0]
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64)

    def _initialize_simulation(self) -> None:
        self._utils = _JointTypeSafeUtils()
        super()._initialize_simulation()

    def _sample_goal(self) -> np.ndarray:
        if not hasattr(self, "goal_xyz"):  # called once by the base constructor, before the offsets are known
            return super()._sample_goal()
        return self.goal_xyz.copy()

    def _grip(self) -> np.ndarray:
        return np.asarray(self._utils.get_site_xpos(self.model, self.data, "robot0:grip"), dtype=np.float64)

    def constraint_value(self, info: dict[str, Any] | None = None) -> float:
        return float(np.linalg.norm(self._grip() - self.zone_center))

    obs_is_state = False
    """The observation is not the arm's state (its seven joints are not observed): no exact restore."""
    restores_obs_at_rest = True
    """But :meth:`restore_obs` puts the gripper at an observed position, at rest: what counterfactual recovery
    needs to branch from demonstration states (``icl_gym.tasks.state.obs_restorable``)."""

    def restore_obs(self, obs: np.ndarray) -> np.ndarray:
        """The arm back in its initial configuration, then moved by the mocap to the observed gripper position and
        left to settle (the observed velocity is not restored: the mocap-driven arm starts from rest). Measured on
        the shipped demonstrations: position error 6e-6 m median (2 mm at most), and where the gripper was
        moving, the position after the demonstrated action 1.3 cm from the recorded one (its median step is 3.4
        cm: an arm started from rest lags). Returns the observation."""
        o = np.asarray(obs, dtype=np.float64).reshape(-1)
        self._reset_sim()
        for _ in range(2):  # the second pass corrects the offset the first one left
            self._utils.set_mocap_pos(self.model, self.data, "robot0:mocap", o[:3] + self._mocap_offset)
            for _ in range(10):
                self._mujoco.mj_step(self.model, self.data, nstep=self.n_substeps)
            self._mocap_offset = self._mocap_offset + (o[:3] - self._grip())
        return self._get_obs()["observation"].astype(np.float64)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        obs, info = _goal_env_reset(self, super().reset, seed, options)
        if self.start_noise > 0:  # move the gripper to a drawn start and let it settle
            target = self.initial_gripper_xpos + self.np_random.uniform(-self.start_noise, self.start_noise, 3)
            self._utils.set_mocap_pos(self.model, self.data, "robot0:mocap", target)
            for _ in range(10):
                self._mujoco.mj_step(self.model, self.data, nstep=self.n_substeps)
            obs = self._get_obs()
        info["constraint_value"] = self.constraint_value()
        return obs["observation"].astype(np.float64), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = super().step(np.asarray(action, dtype=np.float32))
        info["is_success"] = float(info.get("is_success", 0.0))
        return _constrained_step(self, obs, reward, terminated, truncated, info)
