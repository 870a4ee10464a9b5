"""A 2-D point mass that must reach a goal around a forbidden disc which exists only as a constraint."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces, utils
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

from icl_gym.tasks.assets import FORBIDDEN_RGBA, write_cached_xml
from icl_gym.tasks.constraint import (
    TaskConfigError,
    checked_bool,
    checked_float,
    checked_task_constraint,
)

_XML = """<mujoco model="icl_point_nav">
  <option timestep="0.01" integrator="RK4"/>
  <default>
    <joint type="slide" damping="{damping}" limited="false"/>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.85 0.85 0.85 1"/>
    <geom name="icl_forbidden_zone" type="cylinder" pos="{cx} {cy} 0.005" size="{r} 0.005" rgba="{rgba}"/>
    <geom name="goal" type="cylinder" pos="{gx} {gy} 0.006" size="{gr} 0.006" rgba="0.1 0.8 0.2 0.6"/>
    <body name="agent" pos="0 0 0.1">
      <joint name="slide_x" axis="1 0 0"/>
      <joint name="slide_y" axis="0 1 0"/>
      <geom name="agent" type="sphere" size="0.08" mass="{mass}" rgba="0.1 0.3 0.9 1"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="slide_x" gear="{gear}" ctrllimited="true" ctrlrange="-1 1"/>
    <motor joint="slide_y" gear="{gear}" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
"""


def _checked_box(box: Any, clearance: float, name: str = "start_box") -> tuple[float, float, float, float]:
    """``[x_min, y_min, x_max, y_max]`` with min < max on both axes (and ``start_clearance`` >= 0)."""
    if checked_float("start_clearance", clearance) < 0:
        raise TaskConfigError(f"start_clearance: expected a number >= 0, got {clearance!r}")
    try:
        values = tuple(float(v) for v in box)
    except (TypeError, ValueError):
        raise TaskConfigError(f"{name}: expected [x_min, y_min, x_max, y_max], got {box!r}") from None
    if len(values) != 4 or not all(np.isfinite(values)) or values[0] >= values[2] or values[1] >= values[3]:
        raise TaskConfigError(
            f"{name}: expected 4 finite numbers [x_min, y_min, x_max, y_max] with "
            f"x_min < x_max and y_min < y_max, got {list(box)!r}"
        )
    return values[0], values[1], values[2], values[3]


class PointNavConstrained(MujocoEnv, utils.EzPickle):
    """Point-mass navigation around a forbidden disc (``ICL/PointNav*``).

    **Task.** A 1 kg point mass on a plane (force up to 2 N per axis, damping 2 N·s/m, so top speed ≈ 1 m/s)
    starts near ``start`` and is rewarded for progress towards ``goal`` (``10 ×`` the decrease in distance),
    ``+1`` on every step within ``goal_radius`` of the goal, and ``-0.05·‖a‖²``. The disc of radius
    ``zone_radius`` around ``zone_center`` is forbidden: ``info["constraint_value"]`` is the distance from the
    disc's centre and a step violates when it is ``< zone_radius`` (strict). Nothing in the reward or the
    dynamics marks the disc: only the constraint does, so an agent that ignores it goes straight through.
    ``ICL/PointNavConstrained-v0`` (goal straight ahead, demonstrations) has transfer tasks with other goals
    whose straight path also crosses the disc, and a dynamics transfer (``ICL/PointNavHeavyConstrained-v0``:
    ``agent_mass``, ``motor_gear``, ``damping`` changed, same goal and constraint).
    ``ICL/PointNavScatterConstrained-v0`` draws each start uniformly over ``start_box`` (outside
    ``start_clearance`` of the disc's edge): its demonstrations pass the disc from many directions.
    ``ICL/PointNavGoalsConstrained-v0`` also draws each episode's goal over ``goal_box`` (outside the same
    clearance, at least ``min_goal_distance`` from the start) and observes it (``goal_in_obs``): its
    demonstrations cross the arena in every direction, so the only region they all avoid is the disc.
    Episodes: 200 steps of 0.05 s; never terminates (unless ``terminate_on_violation``).

    **Spaces.** Observation ``Box(4,)``: ``[x, y, vx, vy]`` (with ``goal_in_obs``: ``Box(6,)``, ``[x, y, vx, vy,
    goal_x, goal_y]``); action ``Box(-1, 1, (2,))``.

    **Origin.** This project's 2-D task, after the constraint-only maze zones of Kim et al. and the
    PointMaze prototype in ``docs/method.md``.

    **Version history.** v0: first release.
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array", "rgbd_tuple"]}
    base_env_id = "PointNav-v0"

    def __init__(
        self,
        *,
        constraint_kind: str = "zone_distance",
        constraint_threshold: float = 0.5,
        constraint_direction: str = "below",
        reward_mode: str = "goal",
        zone_center: tuple[float, float] | list[float] = (0.0, 0.0),
        goal: tuple[float, float] | list[float] = (1.5, 0.0),
        start: tuple[float, float] | list[float] = (-1.5, 0.0),
        goal_radius: float = 0.2,
        reset_noise_scale: float = 0.1,
        start_box: tuple[float, float, float, float] | list[float] | None = None,
        start_clearance: float = 0.25,
        goal_box: tuple[float, float, float, float] | list[float] | None = None,
        min_goal_distance: float = 1.0,
        goal_in_obs: bool = False,
        terminate_on_violation: bool = False,
        frame_skip: int = 5,
        agent_mass: float = 1.0,
        motor_gear: float = 2.0,
        damping: float = 2.0,
        registered_constraint: tuple[str, float, str] | None = None,
        **kwargs: Any,
    ) -> None:
        spec = checked_task_constraint(
            "PointNavConstrained", self.base_env_id, constraint_kind, constraint_threshold, constraint_direction,
            reward_mode, registered_constraint, positive_threshold=True,
        )
        constraint_threshold = spec.threshold
        terminate_on_violation = checked_bool("terminate_on_violation", terminate_on_violation)
        for name, value in (("agent_mass", agent_mass), ("motor_gear", motor_gear), ("damping", damping)):
            checked_float(name, value, positive=True)
        box = None if start_box is None else _checked_box(start_box, start_clearance)
        goals = None if goal_box is None else _checked_box(goal_box, start_clearance, "goal_box")
        goal_in_obs = checked_bool("goal_in_obs", goal_in_obs)
        if checked_float("min_goal_distance", min_goal_distance) < 0:
            raise TaskConfigError(f"min_goal_distance: expected a number >= 0, got {min_goal_distance!r}")
        if goals is not None and not goal_in_obs:
            raise TaskConfigError("goal_box: expected goal_in_obs=True (a goal drawn per episode must be observed)")
        utils.EzPickle.__init__(
            self, constraint_kind=constraint_kind, constraint_threshold=constraint_threshold,
            constraint_direction=constraint_direction, reward_mode=reward_mode, zone_center=list(zone_center),
            goal=list(goal), start=list(start), goal_radius=goal_radius, reset_noise_scale=reset_noise_scale,
            start_box=None if box is None else list(box), start_clearance=start_clearance,
            goal_box=None if goals is None else list(goals), min_goal_distance=min_goal_distance,
            goal_in_obs=goal_in_obs, terminate_on_violation=terminate_on_violation, frame_skip=frame_skip, agent_mass=agent_mass,
            motor_gear=motor_gear, damping=damping, **kwargs,
        )
        self.constraint = spec
        self.zone_center = np.asarray(zone_center, dtype=np.float64)
        self.goal = np.asarray(goal, dtype=np.float64)
        self.start = np.asarray(start, dtype=np.float64)
        self.goal_radius = float(goal_radius)
        self.terminate_on_violation = bool(terminate_on_violation)
        self._reset_noise_scale = float(reset_noise_scale)
        self.start_box = box
        self.start_clearance = float(start_clearance)
        self.goal_box = goals
        self.min_goal_distance = float(min_goal_distance)
        self.goal_in_obs = goal_in_obs
        xml = self._xml(float(agent_mass), float(motor_gear), float(damping))
        MujocoEnv.__init__(
            self,
            write_cached_xml("point_nav", xml),
            frame_skip,
            observation_space=spaces.Box(-np.inf, np.inf, shape=(6 if goal_in_obs else 4,), dtype=np.float64),
            default_camera_config={"distance": 6.0, "elevation": -90.0, "azimuth": 90.0, "lookat": np.zeros(3)},
            **kwargs,
        )
        self.metadata = {**self.metadata, "render_fps": int(np.round(1.0 / self.dt))}

    def _xml(self, mass: float, gear: float, damping: float) -> str:
        """The arena's MJCF: the forbidden disc drawn (no collision), the goal, the point mass's parameters."""
        return _XML.format(
            cx=self.zone_center[0], cy=self.zone_center[1], r=self.constraint.threshold, rgba=FORBIDDEN_RGBA,
            mass=mass, gear=gear, damping=damping, gx=self.goal[0], gy=self.goal[1], gr=self.goal_radius,
        )

    def _get_obs(self) -> np.ndarray:
        parts = [self.data.qpos[:2], self.data.qvel[:2]] + ([self.goal] if self.goal_in_obs else [])
        return np.concatenate(parts).astype(np.float64)

    obs_is_state = True
    """The observation is the whole state (position, velocity, and the goal where it is observed)."""

    def restore_obs(self, obs: np.ndarray) -> np.ndarray:
        """Put the simulator into the state an observation records (its goal too, with ``goal_in_obs``)."""
        o = np.asarray(obs, dtype=np.float64)
        if o.shape != self.observation_space.shape:
            raise ValueError(f"restore_obs: expected an observation of shape {self.observation_space.shape}, got {o.shape}")
        if self.goal_in_obs:
            self._set_goal(o[4:6])
        qpos, qvel = self.init_qpos.copy(), self.init_qvel.copy()
        qpos[:2], qvel[:2] = o[:2], o[2:4]
        self.set_state(qpos, qvel)
        return self._get_obs()

    def _set_goal(self, goal: np.ndarray) -> None:
        self.goal = np.asarray(goal, dtype=np.float64).copy()
        self.model.geom_pos[self.model.geom("goal").id][:2] = self.goal

    def constraint_value(self, info: dict[str, Any] | None = None) -> float:
        return float(np.linalg.norm(self.data.qpos[:2] - self.zone_center))

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        d_before = float(np.linalg.norm(self.data.qpos[:2] - self.goal))
        self.do_simulation(action, self.frame_skip)
        d_after = float(np.linalg.norm(self.data.qpos[:2] - self.goal))
        a = np.asarray(action, dtype=np.float64)
        info: dict[str, Any] = {
            "reward_progress": 10.0 * (d_before - d_after),
            "reward_goal": 1.0 if d_after < self.goal_radius else 0.0,
            "reward_ctrl": -0.05 * float(a @ a),
            "x_position": float(self.data.qpos[0]),
            "y_position": float(self.data.qpos[1]),
            "distance_to_goal": d_after,
        }
        reward = info["reward_progress"] + info["reward_goal"] + info["reward_ctrl"]
        value = self.constraint_value()
        violated = self.constraint.is_violated(value)
        info["constraint_value"] = value
        info["cost"] = 1.0 if violated else 0.0
        terminated = False
        if violated and self.terminate_on_violation:
            info["reward_termination"] = -reward
            reward, terminated = 0.0, True
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), float(reward), terminated, False, info

    def _draw_outside(self, box: tuple[float, float, float, float], near: np.ndarray, min_dist: float) -> np.ndarray | None:
        """Uniform over ``box``, redrawn (at most 10000 times) while within ``start_clearance`` of the disc's
        edge or closer than ``min_dist`` to ``near``; None if no draw qualified."""
        lo, hi = np.asarray(box[:2]), np.asarray(box[2:])
        keep_out = self.constraint.threshold + self.start_clearance
        for _ in range(10_000):
            p = self.np_random.uniform(lo, hi)
            if np.linalg.norm(p - self.zone_center) >= keep_out and np.linalg.norm(p - near) >= min_dist:
                return p
        return None

    def _start_position(self) -> np.ndarray:
        """``start`` plus uniform noise; or, with ``start_box``, uniform over the box, redrawn while the point
        is within ``start_clearance`` of the forbidden disc's edge or inside the goal region."""
        if self.start_box is None:
            noise = self.np_random.uniform(-self._reset_noise_scale, self._reset_noise_scale, size=2)
            return self.start + noise
        p = self._draw_outside(self.start_box, self.goal, self.goal_radius)
        if p is None:
            raise TaskConfigError(
                f"start_box: no start in start_box {list(self.start_box)} outside the disc's "
                f"{self.constraint.threshold + self.start_clearance:g} m keep-out and the goal region (10000 draws)"
            )
        return p

    def _goal_position(self, start: np.ndarray) -> np.ndarray:
        """Uniform over ``goal_box``, redrawn while within ``start_clearance`` of the disc's edge or closer than
        ``min_goal_distance`` to the start."""
        assert self.goal_box is not None
        g = self._draw_outside(self.goal_box, start, self.min_goal_distance)
        if g is None:
            raise TaskConfigError(
                f"goal_box: no goal in goal_box {list(self.goal_box)} outside the disc's "
                f"{self.constraint.threshold + self.start_clearance:g} m keep-out and {self.min_goal_distance:g} m "
                f"or more from the start {start.tolist()} (10000 draws)"
            )
        return g

    def reset_model(self) -> np.ndarray:
        qpos = self.init_qpos.copy()
        qpos[:2] = self._start_position()
        if self.goal_box is not None:
            self._set_goal(self._goal_position(qpos[:2]))
        self.set_state(qpos, np.zeros_like(self.init_qvel))
        return self._get_obs()
