"""The constrained tasks: declarative definitions (``registry/``), env classes, and their registration."""

from icl_gym.tasks.constraint import ConstraintSpec, TaskConfigError
from icl_gym.tasks.registry import (
    RegistryError,
    TaskDefinition,
    UnknownTaskError,
    load_definitions,
    register_all,
    registered_ids,
    task_definition,
)

__all__ = [
    "ConstraintSpec",
    "RegistryError",
    "TaskConfigError",
    "TaskDefinition",
    "UnknownTaskError",
    "load_definitions",
    "register_all",
    "registered_ids",
    "task_definition",
]
