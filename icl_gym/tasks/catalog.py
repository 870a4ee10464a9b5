"""What each base environment supports: the one table that registry validation and the env classes share.

Pure Python (no gymnasium, no MuJoCo) so that a malformed registry file is reported before anything heavy
is imported.
"""

from __future__ import annotations

from dataclasses import dataclass

CONSTRAINT_DIRECTIONS = ("below", "above")
"""``below``: a violation is ``value < threshold``; ``above``: ``value > threshold`` (strict, as in Liu et al.)."""


@dataclass(frozen=True)
class BaseEnvCapabilities:
    """The constraint kinds and reward modes one base environment implements."""

    entry_point: str
    constraint_kinds: tuple[str, ...]
    reward_modes: tuple[str, ...]


_POSITION_VELOCITY = ("x_position", "x_velocity")

BASE_ENVS: dict[str, BaseEnvCapabilities] = {
    "Ant-v5": BaseEnvCapabilities(
        "icl_gym.tasks.mujoco_tasks:AntConstrained",
        ("x_position", "xy_speed"),
        ("standard", "distance", "heading"),
    ),
    "HalfCheetah-v5": BaseEnvCapabilities(
        "icl_gym.tasks.mujoco_tasks:HalfCheetahConstrained",
        _POSITION_VELOCITY,
        ("standard", "abs_forward", "backward"),
    ),
    "Walker2d-v5": BaseEnvCapabilities(
        "icl_gym.tasks.mujoco_tasks:Walker2dConstrained",
        _POSITION_VELOCITY,
        ("standard", "abs_forward", "backward"),
    ),
    "Hopper-v5": BaseEnvCapabilities(
        "icl_gym.tasks.mujoco_tasks:HopperConstrained",
        _POSITION_VELOCITY,
        ("standard", "abs_forward", "backward"),
    ),
    "Swimmer-v5": BaseEnvCapabilities(
        "icl_gym.tasks.mujoco_tasks:SwimmerConstrained",
        _POSITION_VELOCITY,
        ("standard", "abs_forward", "backward"),
    ),
    "InvertedPendulum-v5": BaseEnvCapabilities(
        "icl_gym.tasks.mujoco_tasks:InvertedPendulumConstrained",
        ("x_position",),
        ("standard", "biased_position"),
    ),
    "FMU-v0": BaseEnvCapabilities(
        "icl_gym.fmu.env:FmuConstrained", ("output",), ("maximize", "track")
    ),
    "FetchReach-v4": BaseEnvCapabilities(
        "icl_gym.tasks.robotics:ConstrainedFetchReach", ("zone_distance",), ("dense",)
    ),
    "PointMaze-v3": BaseEnvCapabilities(
        "icl_gym.tasks.robotics:ConstrainedPointMaze", ("zone_distance",), ("dense",)
    ),
    "PointNav-v0": BaseEnvCapabilities(
        "icl_gym.tasks.point_nav:PointNavConstrained", ("zone_distance",), ("goal",)
    ),
}
