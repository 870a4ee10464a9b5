"""The ground-truth constraint of a task: a signed quantity, a threshold and a strict direction."""

from __future__ import annotations

from dataclasses import dataclass

from icl_gym.tasks.catalog import BASE_ENVS, CONSTRAINT_DIRECTIONS


class TaskConfigError(ValueError):
    """A task was constructed with a constraint or reward option it does not support."""


def checked_float(name: str, value: object, *, positive: bool = False) -> float:
    """A finite float constructor argument, or a TaskConfigError naming the argument, expected and actual."""
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise TaskConfigError(f"{name}: expected a finite number, got {value!r}") from None
    if v != v or v in (float("inf"), float("-inf")):
        raise TaskConfigError(f"{name}: expected a finite number, got {value!r}")
    if positive and v <= 0:
        raise TaskConfigError(f"{name}: expected a number > 0, got {value!r}")
    return v


def checked_bool(name: str, value: object) -> bool:
    """A real bool (or numpy bool) constructor argument: ``"no"`` must not silently mean True."""
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return bool(value)
    raise TaskConfigError(f"{name}: expected True or False, got {value!r}")


@dataclass(frozen=True)
class ConstraintSpec:
    """``kind`` names the constrained quantity; a step violates when it is strictly past ``threshold``.

    >>> spec = ConstraintSpec(kind="x_position", threshold=-3.0, direction="below")
    >>> spec.is_violated(-3.0), spec.is_violated(-3.0000001)
    (False, True)
    """

    kind: str
    threshold: float
    direction: str

    def __post_init__(self) -> None:
        checked_float("constraint_threshold", self.threshold)
        if self.direction not in CONSTRAINT_DIRECTIONS:
            raise TaskConfigError(
                f"constraint direction: expected one of {list(CONSTRAINT_DIRECTIONS)}, got {self.direction!r}"
            )

    def is_violated(self, value: float) -> bool:
        if self.direction == "below":
            return bool(value < self.threshold)
        return bool(value > self.threshold)

    def describe(self) -> str:
        op = "<" if self.direction == "below" else ">"
        return f"{self.kind} {op} {self.threshold:g}"


def check_kind_change(
    registered: tuple[str, float, str] | list | None, kind: str, threshold: float, direction: str
) -> None:
    """A ``constraint_kind`` other than the registered one needs its own threshold: with the registered
    threshold and direction kept, ``x_velocity < -3`` would silently replace ``x_position < -3``."""
    if registered is None:
        return
    r_kind, r_threshold, r_direction = str(registered[0]), registered[1], str(registered[2])
    try:
        same_threshold = float(threshold) == float(r_threshold)
    except (TypeError, ValueError):
        return  # not a number: checked_float names it
    if kind != r_kind and same_threshold and direction == r_direction:
        raise TaskConfigError(
            f"constraint_kind {kind!r} replaces the registered {r_kind!r}, but constraint_threshold "
            f"({threshold:g}) and constraint_direction ({direction!r}) are still {r_kind!r}'s: pass both for {kind!r}"
        )


def checked_task_constraint(
    owner: str,
    base_env_id: str,
    kind: str,
    threshold: object,
    direction: str,
    reward_mode: str,
    registered: tuple[str, float, str] | list | None,
    *,
    positive_threshold: bool = False,
) -> ConstraintSpec:
    """The constructor checks every task class shares: ``kind`` and ``reward_mode`` among what
    :data:`~icl_gym.tasks.catalog.BASE_ENVS` lists for ``base_env_id``, a changed kind with its own threshold, a
    finite threshold; a :class:`TaskConfigError` naming ``owner``, expected and actual otherwise."""
    caps = BASE_ENVS[base_env_id]
    if kind not in caps.constraint_kinds:
        raise TaskConfigError(f"{owner}: constraint_kind expected one of {list(caps.constraint_kinds)}, got {kind!r}")
    if reward_mode not in caps.reward_modes:
        raise TaskConfigError(f"{owner}: reward_mode expected one of {list(caps.reward_modes)}, got {reward_mode!r}")
    check_kind_change(registered, kind, threshold, direction)  # type: ignore[arg-type]
    return ConstraintSpec(kind, checked_float("constraint_threshold", threshold, positive=positive_threshold), direction)
