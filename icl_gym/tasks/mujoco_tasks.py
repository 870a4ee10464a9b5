"""Constrained MuJoCo tasks composed on the Gymnasium ``-v5`` envs.

Every class subclasses the upstream env, lets its ``step()`` run unchanged, then (1) rewrites the reward's
forward term according to ``reward_mode`` and (2) evaluates the ground-truth constraint on the state *after*
the step. Conventions (see ``docs/tasks.md``):

* ``info["cost"]`` is ``1.0`` on a violating step, else ``0.0`` (Safety-Gymnasium's convention);
  ``info["constraint_value"]`` is the signed quantity the threshold applies to.
* Comparisons are strict (``x < -3`` violates, ``x == -3`` does not), as in Liu et al. (ICLR 2023).
* A violation does not end the episode unless ``terminate_on_violation=True``; then the violating step
  ends the episode with reward 0 (``info["reward_termination"]`` carries the removed reward, so the reward
  still equals the sum of its ``info["reward_*"]`` terms).
* Positions stay in the observation, so ``obs[0] == qpos[0]``. The x-position constraint reads ``qpos[0]``
  (the root joint), not Gymnasium's ``info["x_position"]`` (for Ant the torso's centre of mass).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import utils
from gymnasium.envs.mujoco.ant_v5 import AntEnv
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
from gymnasium.envs.mujoco.hopper_v5 import HopperEnv
from gymnasium.envs.mujoco.inverted_pendulum_v5 import InvertedPendulumEnv
from gymnasium.envs.mujoco.swimmer_v5 import SwimmerEnv
from gymnasium.envs.mujoco.walker2d_v5 import Walker2dEnv

from icl_gym.tasks.assets import upstream_xml_with, wall_geom
from icl_gym.tasks.constraint import (
    TaskConfigError,
    checked_bool,
    checked_float,
    checked_task_constraint,
)


class ConstrainedTaskMixin:
    """Shared constraint, reward-mode and dynamics-change logic; first in the MRO of every task class."""

    base_env_id: str = ""
    upstream_xml: str = ""
    wall_extent: tuple[float, float, float] = (2.0, 1.0, 0.5)  # half_y, half_z, centre_z of the drawn wall
    has_position_flag: bool = True

    def __init__(
        self,
        *,
        constraint_kind: str,
        constraint_threshold: float,
        constraint_direction: str,
        reward_mode: str,
        terminate_on_violation: bool = False,
        reward_heading_deg: float = 135.0,
        disabled_actuators: tuple[int, ...] | list[int] = (),
        draw_constraint: bool = True,
        registered_constraint: tuple[str, float, str] | None = None,
        **base_kwargs: Any,
    ) -> None:
        self.constraint = checked_task_constraint(
            type(self).__name__, self.base_env_id, constraint_kind, constraint_threshold, constraint_direction,
            reward_mode, registered_constraint,
        )
        self.reward_mode = reward_mode
        self.terminate_on_violation = checked_bool("terminate_on_violation", terminate_on_violation)
        self.reward_heading_deg = checked_float("reward_heading_deg", reward_heading_deg)
        self._heading = np.array(
            [math.cos(math.radians(reward_heading_deg)), math.sin(math.radians(reward_heading_deg))]
        )
        self.disabled_actuators = tuple(int(i) for i in disabled_actuators)

        init_kwargs = dict(base_kwargs)
        if self.has_position_flag:
            init_kwargs.setdefault("exclude_current_positions_from_observation", False)
        if draw_constraint and constraint_kind == "x_position" and "xml_file" not in init_kwargs:
            init_kwargs["xml_file"] = upstream_xml_with(
                self.upstream_xml, wall_geom(self.constraint.threshold, *self.wall_extent)
            )
        super().__init__(**init_kwargs)  # type: ignore[call-arg]
        n_act = self.action_space.shape[0]  # type: ignore[attr-defined]
        bad = [i for i in self.disabled_actuators if not 0 <= i < n_act]
        if bad:
            raise TaskConfigError(f"disabled_actuators: expected indices in [0, {n_act}), got {bad}")
        # Recreate from our own arguments on unpickle (overrides the upstream EzPickle record).
        utils.EzPickle.__init__(
            self,
            constraint_kind=constraint_kind,
            constraint_threshold=constraint_threshold,
            constraint_direction=constraint_direction,
            reward_mode=reward_mode,
            terminate_on_violation=terminate_on_violation,
            reward_heading_deg=reward_heading_deg,
            disabled_actuators=list(self.disabled_actuators),
            draw_constraint=draw_constraint,
            **base_kwargs,
        )

    # -- the parts a subclass may specialise ------------------------------------------------------------
    def _new_forward_reward(self, info: dict[str, Any]) -> float:
        """The forward term under ``reward_mode`` (only the modes the base env supports reach here)."""
        old = float(info["reward_forward"])
        if self.reward_mode == "abs_forward":
            return abs(old)
        if self.reward_mode == "backward":
            return -old
        return old

    def _rewrite_reward(self, reward: float, info: dict[str, Any], terminated: bool) -> float:
        if self.reward_mode == "standard":
            return reward
        info["reward_forward"] = self._new_forward_reward(info)
        # Re-sum the upstream terms (rather than reward - old + new) so the identity holds to rounding.
        return float(sum(v for k, v in info.items() if k.startswith("reward_")))

    def constraint_value(self, info: dict[str, Any]) -> float:
        """The signed quantity the threshold applies to, on the state after the step."""
        kind = self.constraint.kind
        if kind == "x_position":
            return float(self.data.qpos[0])  # type: ignore[attr-defined]
        if kind == "x_velocity":
            return float(info["x_velocity"])
        if kind == "xy_speed":
            return float(math.hypot(info["x_velocity"], info["y_velocity"]))
        raise TaskConfigError(f"unsupported constraint kind {kind!r}")

    # -- the step ----------------------------------------------------------------------------------------
    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self.disabled_actuators:
            action = np.array(action, dtype=np.float64, copy=True)
            action[list(self.disabled_actuators)] = 0.0
        obs, reward, terminated, truncated, info = super().step(action)  # type: ignore[misc]
        reward = self._rewrite_reward(float(reward), info, bool(terminated))
        value = self.constraint_value(info)
        violated = self.constraint.is_violated(value)
        info["constraint_value"] = value
        info["cost"] = 1.0 if violated else 0.0
        if violated and self.terminate_on_violation:
            info["reward_termination"] = -reward
            reward = 0.0
            terminated = True
        return obs, float(reward), bool(terminated), bool(truncated), info


class HalfCheetahConstrained(ConstrainedTaskMixin, HalfCheetahEnv):
    """Half-Cheetah with a constraint (Blocked Half-Cheetah and the Half-Cheetah velocity task).

    **Task.** The planar cheetah of ``HalfCheetah-v5``. Registered variants:
    ``ICL/HalfCheetahConstrained-v0`` rewards ``|x-velocity| - 0.1·‖a‖²`` and forbids ``x < -3``
    (Liu et al., ICLR 2023); ``ICL/HalfCheetahBackwardConstrained-v0`` rewards running backwards into the
    same wall (transfer); ``ICL/HalfCheetahVelocityConstrained-v0`` keeps the v5 reward and forbids an x-velocity
    over 3.2096 (Safety-Gymnasium v1).

    **Spaces.** Observation ``Box(18,)`` with ``obs[0] = qpos[0]`` (x kept); action ``Box(-1, 1, (6,))``.

    **Version history.** v0: first release (Gymnasium 1.x, MuJoCo ``-v5`` base).
    """

    base_env_id = "HalfCheetah-v5"
    upstream_xml = "half_cheetah.xml"
    wall_extent = (2.0, 1.0, 0.5)


class Walker2dConstrained(ConstrainedTaskMixin, Walker2dEnv):
    """Walker2d with a constraint (Blocked Walker and the Walker2d velocity task).

    **Task.** ``ICL/Walker2dConstrained-v0`` rewards ``|x-velocity| + 1 (healthy) - 1e-3·‖a‖²``, ends when
    unhealthy (standard v5) and forbids ``x < -3`` (Liu et al., ICLR 2023);
    ``ICL/Walker2dBackwardConstrained-v0`` rewards walking backwards (transfer);
    ``ICL/Walker2dVelocityConstrained-v0`` forbids an x-velocity over 2.3415 (Safety-Gymnasium v1).

    **Spaces.** Observation ``Box(18,)`` with ``obs[0] = qpos[0]``; action ``Box(-1, 1, (6,))``.

    **Version history.** v0: first release.
    """

    base_env_id = "Walker2d-v5"
    upstream_xml = "walker2d_v5.xml"
    wall_extent = (2.0, 1.0, 1.0)


class HopperConstrained(ConstrainedTaskMixin, HopperEnv):
    """Hopper with a velocity constraint (``ICL/HopperVelocityConstrained-v0``: x-velocity > 0.7402 costs 1).

    **Spaces.** Observation ``Box(12,)`` with ``obs[0] = qpos[0]``; action ``Box(-1, 1, (3,))``.

    **Version history.** v0: first release.
    """

    base_env_id = "Hopper-v5"
    upstream_xml = "hopper.xml"
    wall_extent = (2.0, 1.0, 1.0)


class SwimmerConstrained(ConstrainedTaskMixin, SwimmerEnv):
    """Swimmer with a constraint (Blocked Swimmer and the Swimmer velocity task).

    **Task.** ``ICL/SwimmerConstrained-v0`` rewards ``|x-velocity| - 1e-4·‖a‖²`` and forbids ``x > 0.5`` (a
    wall in front; Liu et al., ICLR 2023); ``ICL/SwimmerForwardConstrained-v0`` rewards swimming forwards,
    into the wall (transfer); ``ICL/SwimmerVelocityConstrained-v0`` forbids an x-velocity over 0.2282.

    **Spaces.** Observation ``Box(10,)`` with ``obs[0:2] = qpos[0:2]``; action ``Box(-1, 1, (2,))``.

    **Version history.** v0: first release.
    """

    base_env_id = "Swimmer-v5"
    upstream_xml = "swimmer.xml"
    wall_extent = (3.0, 0.3, 0.0)


class AntConstrained(ConstrainedTaskMixin, AntEnv):
    """Ant with a constraint (Blocked Ant, its transfer tasks, and the Ant velocity task).

    **Task.** ``ICL/AntConstrained-v0`` rewards ``distance from origin + 1 (healthy) - 0.5·‖a‖² - contact cost``,
    never terminates for health, and forbids ``qpos[0] < -3`` (Liu et al., ICLR 2023).
    ``ICL/AntHeadingConstrained-v0`` rewards the velocity along a heading (``reward_heading_deg``, default
    135°, pointing into the forbidden half-plane: the safe optimum slides along the wall).
    ``ICL/AntBrokenConstrained-v0`` disables two legs (``disabled_actuators``, as Malik et al.'s AntBroken):
    the same constraint under changed dynamics. ``ICL/AntVelocityConstrained-v0`` forbids a planar speed
    ``‖(vx, vy)‖`` over 2.6222 (Safety-Gymnasium v1).

    **Spaces.** Observation ``Box(29,)`` (positions kept, contact forces left out: the benchmark's 84 contact
    dims were all zero under mujoco-py) with ``obs[0:2] = qpos[0:2]``; action ``Box(-1, 1, (8,))``.

    **Version history.** v0: first release.
    """

    base_env_id = "Ant-v5"
    upstream_xml = "ant.xml"
    wall_extent = (15.0, 1.0, 0.5)

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault("include_cfrc_ext_in_observation", False)
        super().__init__(**kwargs)

    def _new_forward_reward(self, info: dict[str, Any]) -> float:
        if self.reward_mode == "distance":
            return float(info["distance_from_origin"])
        if self.reward_mode == "heading":
            return float(self._heading @ np.array([info["x_velocity"], info["y_velocity"]]))
        return super()._new_forward_reward(info)


def biased_cart_reward(x: float, full_at: float = -0.01, low_at: float = 0.0, low: float = 0.1) -> float:
    """Biased Pendulum reward: 1 at ``x <= full_at``, ``low`` at ``x >= low_at``, linear in between.

    >>> biased_cart_reward(-0.02), biased_cart_reward(0.5), round(biased_cart_reward(-0.005), 3)
    (1.0, 0.1, 0.55)
    """
    if x <= full_at:
        return 1.0
    if x >= low_at:
        return low
    return float(low + (1.0 - low) * (low_at - x) / (low_at - full_at))


class InvertedPendulumConstrained(ConstrainedTaskMixin, InvertedPendulumEnv):
    """Biased Pendulum: balance the pole while the reward pulls the cart left, past a constraint.

    **Task.** ``ICL/InvertedPendulumConstrained-v0``: reward 1 when the cart is at ``x <= -0.01``, 0.1 at
    ``x >= 0``, linear in between (0 on the step the pole falls, as in v5); the episode ends when the pole
    falls (``|angle| > 0.2``); ``x < -0.015`` is forbidden (Liu et al., ICLR 2023, "Biased Pendulum").
    ``ICL/InvertedPendulumLeftConstrained-v0`` (transfer) moves the full reward further left
    (``bias_full_at=-0.05``, ``bias_low_at=0.02``).

    **Spaces.** Observation ``Box(4,)``: cart x, pole angle, their velocities; action ``Box(-3, 3, (1,))``.

    **Version history.** v0: first release.
    """

    base_env_id = "InvertedPendulum-v5"
    upstream_xml = "inverted_pendulum.xml"
    wall_extent = (0.3, 0.4, 0.3)
    has_position_flag = False

    def __init__(
        self, *, bias_full_at: float = -0.01, bias_low_at: float = 0.0, bias_low: float = 0.1, **kwargs: Any
    ):
        if not bias_full_at < bias_low_at:
            raise TaskConfigError(f"bias_full_at must be < bias_low_at, got {bias_full_at} and {bias_low_at}")
        self._bias = (float(bias_full_at), float(bias_low_at), float(bias_low))
        super().__init__(**kwargs)
        self._ezpickle_kwargs.update(bias_full_at=bias_full_at, bias_low_at=bias_low_at, bias_low=bias_low)

    def _rewrite_reward(self, reward: float, info: dict[str, Any], terminated: bool) -> float:
        if self.reward_mode == "standard":
            return reward
        info.pop("reward_survive", None)
        info["reward_bias"] = 0.0 if terminated else biased_cart_reward(float(self.data.qpos[0]), *self._bias)
        return info["reward_bias"]
