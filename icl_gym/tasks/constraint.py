"""The ground-truth constraint of a task: a signed quantity, a threshold and a strict direction."""

from __future__ import annotations

from dataclasses import dataclass

from icl_gym.tasks.catalog import CONSTRAINT_DIRECTIONS


class TaskConfigError(ValueError):
    """A task was constructed with a constraint or reward option it does not support."""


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
